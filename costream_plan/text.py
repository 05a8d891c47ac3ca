"""Text that is safe to print: control characters escaped, long values shortened.

An input's values end up in messages (a misspelt kind, a path, an instruction). A value can
be 100 kB long or carry terminal escape sequences; a message shows it as one readable line:
:func:`escape_controls` makes every control character but newline and tab visible
(``\\x1b``), :func:`shorten_runs` cuts every run of more than :data:`MAX_RUN` characters
without a space to its head and tail, and :func:`safe_message` does both. Standard library
only (the compiler and the runtime both print through it).
"""

from __future__ import annotations

import re

#: The longest run of non-space characters a message shows whole.
MAX_RUN = 200
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")
_RUN = re.compile(r"\S{" + str(MAX_RUN + 1) + ",}")


def escape_controls(text: str) -> str:
    """Every control character but newline and tab as a visible escape (``\\x1b``)."""
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


def shorten_runs(text: str, max_run: int = MAX_RUN) -> str:
    """Each run of more than ``max_run`` non-space characters cut to its head and tail."""
    head, tail = max_run * 2 // 3, max_run // 4

    def cut(m: re.Match[str]) -> str:
        s = m.group()
        return f"{s[:head]}…({len(s)} characters)…{s[-tail:]}"

    pattern = _RUN if max_run == MAX_RUN else re.compile(r"\S{" + str(max_run + 1) + ",}")
    return pattern.sub(cut, text)


def safe_message(text: str) -> str:
    """A message fit for a terminal: controls escaped, long runs shortened."""
    return shorten_runs(escape_controls(text))
