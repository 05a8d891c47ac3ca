"""Run the lint rules over files and folders, apply suppressions, pick the exit code.

Folders are searched recursively for ``task.yaml`` and ``*.task.yaml`` (hidden folders and
``.venv`` skipped). Each file is loaded with :func:`~costream_compiler.loader.load_task`;
a load failure becomes ``CS000`` (unreadable: missing, binary, YAML syntax, ...),
``CS101`` (unknown reference, frame cycle) or ``CS100`` (any other schema/load error).
A file that loads is checked by every rule of :mod:`costream_compiler.lint.rules`.

Suppressions, written in the spec:

* per file: ``lint: {ignore: [CS108]}`` at the top of the task file;
* per line or stage: a YAML comment ``# lint: ignore[CS104]`` (several IDs comma-separated)
  on the line of the finding, or on the first line of the stage it is in;
* per run: ``--ignore`` / ``--select`` on the command line.

Exit code: 2 if any input was unreadable, else 1 if any finding remains, else 0.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from costream_compiler.errors import EXIT_FAILED, EXIT_INVALID_INPUT, EXIT_OK, InputError
from costream_compiler.lint.rules import CHECKS, RULES, Finding, LintContext

UNREADABLE_CODES = {
    "missing-file",
    "binary",
    "yaml-syntax",
    "empty",
    "too-large",
    "alias-bomb",
    "yaml",
    "duplicate-key",
    "not-regular",  # a directory, FIFO or device given as a spec file (safe_io)
    "unreadable",
    "bad-path",
    "too-deep",
    "control-char",
    "yaml-tag",
}
_FRAME_CODES = {"unknown-ref", "frame-cycle"}
_INLINE = re.compile(r"#\s*lint:\s*ignore\[([A-Z0-9,\s]+)\]")
_SKIP_DIRS = {".venv", "node_modules", "__pycache__"}


@dataclass
class LintResult:
    """Findings of one run plus how many files were checked and which were unreadable."""

    findings: list[Finding] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    unreadable: list[str] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        if self.unreadable:
            return EXIT_INVALID_INPUT
        return EXIT_FAILED if self.findings else EXIT_OK


def is_task_file(p: Path) -> bool:
    return p.name == "task.yaml" or p.name.endswith(".task.yaml")


def discover(paths: Iterable[Path]) -> list[Path]:
    """Task files named by ``paths`` (files as given; folders searched recursively)."""
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            for f in sorted(p.rglob("*.yaml")):
                rel = f.relative_to(p).parts[:-1]
                if is_task_file(f) and not any(d.startswith(".") or d in _SKIP_DIRS for d in rel):
                    out.append(f)
        else:
            out.append(p)  # a missing file is reported as unreadable by lint_file
    seen: set[Path] = set()
    return [f for f in out if not (f in seen or seen.add(f))]  # type: ignore[func-returns-value]


def _file_ignores(text: str | None, file: str) -> set[str]:
    """``lint.ignore`` read from the raw YAML (so it works even when the schema fails)."""
    if text is None:
        return set()
    from costream_compiler.yaml_loader import load_yaml_text

    try:
        data = load_yaml_text(text, file).data
    except InputError:
        return set()
    lint = data.get("lint") if isinstance(data, dict) else None
    ign = lint.get("ignore") if isinstance(lint, dict) else None
    return {str(x) for x in ign} if isinstance(ign, list) else set()


def _inline_ignores(text: str | None) -> dict[int, set[str]]:
    out: dict[int, set[str]] = {}
    for i, line in enumerate((text or "").splitlines(), 1):
        m = _INLINE.search(line)
        if m:
            out[i] = {x.strip() for x in m.group(1).split(",") if x.strip()}
    return out


def _from_input_error(e: InputError, fallback_file: str) -> tuple[list[Finding], bool]:
    findings, unreadable = [], False
    for d in e.diagnostics:
        if d.code in UNREADABLE_CODES:
            rule, unreadable = "CS000", True
        elif d.code in _FRAME_CODES:
            rule = "CS101"
        else:
            rule = "CS100"
        loc = d.location
        msg = d.message + (f" (expected {d.expected})" if d.expected else "")
        if d.choices:
            msg += "; valid choices: " + ", ".join(d.choices[:30])
            if len(d.choices) > 30:
                msg += ", ..."
        findings.append(
            Finding(
                rule,
                RULES[rule].severity,
                msg,
                loc.file if loc else fallback_file,
                loc.line if loc else None,
                loc.column if loc else None,
                loc.yaml_path if loc else "",
                end_column=loc.end_column if loc else None,
                source_line=loc.source_line if loc else None,
                suggestion=d.suggestion,
            )
        )
    return findings, unreadable


def _read_or_none(path: Path) -> str | None:
    """The text of a spec file for its suppression comments, or None when unreadable
    (special files are refused without blocking; load_task reports why)."""
    from costream_compiler.yaml_loader import MAX_FILE_BYTES
    from costream_plan.safe_io import SafeIOError, read_text_file

    try:
        return read_text_file(path, what="spec file", max_bytes=MAX_FILE_BYTES)
    except SafeIOError:
        return None


def lint_file(path: Path) -> tuple[list[Finding], bool]:
    """Findings for one task file (before run-level filtering) and whether it was unreadable.

    File-level and inline suppressions written in the task file are applied here.
    """
    from costream_compiler.loader import load_task

    display = str(path)
    text = _read_or_none(path)
    try:
        lt = load_task(path)
    except InputError as e:
        findings, unreadable = _from_input_error(e, display)
    else:
        ctx = LintContext(lt)
        findings = [f for check in CHECKS for f in check(ctx)]
        unreadable = False
    ignored = _file_ignores(text, display)
    inline = {display: _inline_ignores(text)}

    def inline_for(file: str) -> dict[int, set[str]]:
        if file not in inline:  # e.g. the scene file beside the task
            inline[file] = _inline_ignores(_read_or_none(Path(file)))
        return inline[file]

    def keep(f: Finding) -> bool:
        if f.rule in ignored and f.rule != "CS000":
            return False
        marks = inline_for(f.file)
        return not any(
            ln is not None and f.rule in marks.get(ln, ()) for ln in (f.line, f.stage_line)
        )

    return [f for f in findings if keep(f)], unreadable


def lint_paths(
    paths: Sequence[Path], ignore: Iterable[str] = (), select: Iterable[str] = ()
) -> LintResult:
    """Lint every task file under ``paths``; ``ignore``/``select`` filter rule IDs."""
    ign, sel = set(ignore), set(select)
    result = LintResult()
    for p in discover(paths):
        result.files.append(str(p))
        findings, unreadable = lint_file(p)
        if unreadable:
            result.unreadable.append(str(p))
        result.findings.extend(
            f
            for f in findings
            if f.rule == "CS000" or (f.rule not in ign and (not sel or f.rule in sel))
        )
    return result
