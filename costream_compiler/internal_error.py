"""The last line of defence: an unexpected exception becomes one clear line and exit 3.

Every expected failure (bad input, a failed task) has its own message and exit code; an
exception that reaches :func:`costream_compiler.cli.main` is a bug. The user gets one line
saying what failed and where (the innermost frame of the traceback), where the run folder
is if a run was writing one, and how to get the whole traceback (``COSTREAM_DEBUG=1``)
for a bug report, instead of a raw traceback that buries all of that.
"""

from __future__ import annotations

import os
import sys
import traceback
from pathlib import Path

#: Exit code of an unexpected internal error (0 ok, 1 task failed, 2 invalid input).
EXIT_INTERNAL_ERROR = 3
#: Set this environment variable to 1 to see the full traceback of an internal error.
DEBUG_ENV = "COSTREAM_DEBUG"

#: What the running command is doing, for the message: set with :func:`note`.
_context: dict[str, str] = {}


def note(**items: str | os.PathLike[str] | None) -> None:
    """Record context for an internal-error message, e.g. ``note(run_folder=out)``."""
    for k, v in items.items():
        if v is None:
            _context.pop(k, None)
        else:
            _context[k] = os.fspath(v)


def debug_enabled() -> bool:
    return os.environ.get(DEBUG_ENV, "").strip() not in ("", "0", "false", "no")


def internal_error_line(exc: BaseException, command: str | None = None) -> str:
    """The one-line message for ``exc``: what failed, where, run folder, how to debug."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = ""
    if tb:
        frame = tb[-1]
        where = f" at {Path(frame.filename).name}:{frame.lineno} in {frame.name}"
    what = f"`costream {command}`" if command else "costream"
    detail = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    detail = f": {detail[:300]}" if detail else ""
    parts = [f"internal error in {what}: {type(exc).__name__}{detail}{where}"]
    if "run_folder" in _context:
        parts.append(f"run folder: {_context['run_folder']} (may be incomplete)")
    parts.append(f"set {DEBUG_ENV}=1 for the full traceback")
    return "; ".join(parts)


def report(exc: BaseException, command: str | None = None) -> int:
    """Print the message (and the traceback when debugging) to stderr; return exit code 3."""
    if debug_enabled():
        traceback.print_exception(exc, file=sys.stderr)
    print(f"error: {internal_error_line(exc, command)}", file=sys.stderr)
    return EXIT_INTERNAL_ERROR
