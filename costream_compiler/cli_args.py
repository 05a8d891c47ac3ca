"""Command-line spellings that typer cannot parse by itself (no heavy imports here).

``--video`` takes an optional value: ``--video run.mp4`` names the file, a bare
``--video`` (last, or before another option) writes ``video.mp4`` into the run folder.
:func:`optional_values` rewrites a bare one to ``--video=`` (an empty value) before typer
parses the line; the run command reads the empty value as "in the run folder".
"""

from __future__ import annotations

#: options whose value may be left out (an empty value stands for the default place)
OPTIONAL_VALUE_OPTIONS: tuple[str, ...] = ("--video",)


def optional_values(argv: list[str]) -> list[str]:
    """``argv`` with each bare optional-value option given an empty value."""
    out: list[str] = []
    for i, a in enumerate(argv):
        if a == "--":
            return out + argv[i:]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if a in OPTIONAL_VALUE_OPTIONS and (nxt is None or (nxt.startswith("-") and nxt != "-")):
            out.append(f"{a}=")
        else:
            out.append(a)
    return out
