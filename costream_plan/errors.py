"""The root of CoStream's exception hierarchy and the plan's own error.

Both the compiler and the runtime raise subclasses of :class:`CostreamError`; the CLI maps
``exit_code`` to the process exit status (0 ok, 1 task or run failed, 2 invalid input).
"""

from __future__ import annotations

from collections.abc import Sequence

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INVALID_INPUT = 2


class CostreamError(Exception):
    """Root of every CoStream error."""

    exit_code: int = EXIT_FAILED


class PlanError(CostreamError):
    """A plan file that cannot be trusted: unreadable, malformed, tampered, for another
    platform or calibration, beyond the runtime's safety envelope, or badly signed.

    Attributes:
        reason: a short machine-readable kind (``not-json``, ``schema``, ``tampered``,
            ``envelope``, ``signature``, ...).
        problems: one line per offending field (``stages[3].bounds.force_n = 1e6 > 50``).
    """

    exit_code = EXIT_INVALID_INPUT

    def __init__(self, reason: str, message: str, problems: Sequence[str] = ()) -> None:
        self.reason = reason
        self.problems = list(problems)
        text = message
        if self.problems:
            text += "\n" + "\n".join(f"  {p}" for p in self.problems)
        super().__init__(text)
