"""Run the lint rules over files and folders, apply suppressions, pick the exit code.

Folders are searched recursively for YAML files (``*.yaml``, ``*.yml``; hidden folders and
``.venv`` skipped): each is checked as a task when it is named ``task.yaml`` /
``*.task.yaml`` or reads as one (a mapping with ``instruction``, ``stages`` or
``template``); a scene file a task names is checked with that task; any other is listed
as skipped, with the reason. Each task is loaded with
:func:`~costream_compiler.loader.load_task`; a load failure becomes ``CS000`` (unreadable:
missing, binary, YAML syntax, ...), ``CS101`` (unknown reference, frame cycle) or ``CS100``
(any other schema/load error). A file that loads is checked by every rule of
:mod:`costream_compiler.lint.rules` and compiled (``CS114``-``CS116``: what the compiler
refuses), so a file that lints clean compiles. Schema errors inside some stages do not hide
the rest: those stages are dropped and the rest is checked (:mod:`.salvage`).

Suppressions, written in the spec:

* per file: ``lint: {ignore: [CS108]}`` at the top of the task file;
* per line or stage: a YAML comment ``# lint: ignore[CS104]`` (several IDs comma-separated)
  on the line of the finding, or on the first line of the stage it is in;
* per run: ``--ignore`` / ``--select`` on the command line.

``--select`` / ``--ignore`` filter every rule, ``CS000`` included; an unreadable input
still makes the exit code 2.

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
    """Findings of one run, the files checked, the unreadable ones, and the YAML files of
    the folders searched that were not checked (with why)."""

    findings: list[Finding] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    unreadable: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    #: files checked only in part (stages with schema errors dropped)
    partial: list[str] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        if self.unreadable:
            return EXIT_INVALID_INPUT
        return EXIT_FAILED if self.findings else EXIT_OK


def is_task_file(p: Path) -> bool:
    return p.name == "task.yaml" or p.name.endswith(".task.yaml")


_TASK_KEYS = ("instruction", "stages", "template")


def _peek(p: Path) -> tuple[str, str | None]:
    """What a YAML file found in a folder is: ``("task", SCENE)`` when it reads as a task
    (SCENE: the scene file it names, or None), else ``("other", why it is not checked)``.
    A file that cannot be read or parsed counts as a task: lint then says what is wrong."""
    from costream_compiler.yaml_loader import load_yaml_text

    text = _read_or_none(p)
    if text is None:
        return "task", None
    try:
        data = load_yaml_text(text, str(p)).data
    except InputError:
        return "task", None
    if isinstance(data, dict) and any(k in data for k in _TASK_KEYS):
        scene = data.get("scene")
        return "task", scene if isinstance(scene, str) else None
    if isinstance(data, dict) and "objects" in data:
        return "other", "a scene file no task here names"
    return "other", "not a task (no 'instruction', 'stages' or 'template' key)"


def discover_all(paths: Iterable[Path]) -> tuple[list[Path], list[tuple[str, str]]]:
    """Task files named by ``paths`` (files as given; folders searched recursively) and
    the YAML files of those folders that are not checked, each with the reason."""
    out: list[Path] = []
    others: list[tuple[Path, str]] = []
    scenes: set[Path] = set()
    for p in paths:
        if not p.is_dir():
            out.append(p)  # a missing file is reported as unreadable by lint_file
            continue
        found = sorted({*p.rglob("*.yaml"), *p.rglob("*.yml")})
        for f in found:
            rel = f.relative_to(p).parts[:-1]
            if any(d.startswith(".") or d in _SKIP_DIRS for d in rel) or not f.is_file():
                continue
            kind, info = _peek(f)
            if kind == "task" or is_task_file(f):  # by name: checked whatever it holds
                out.append(f)
                if kind == "task" and info:
                    scenes.add((f.parent / info).resolve())
            else:
                others.append((f, info or ""))
    seen: set[Path] = set()
    tasks = [f for f in out if not (f in seen or seen.add(f))]  # type: ignore[func-returns-value]
    skipped = [(str(f), why) for f, why in others if f.resolve() not in scenes]
    return tasks, skipped


def discover(paths: Iterable[Path]) -> list[Path]:
    """Task files named by ``paths`` (files as given; folders searched recursively)."""
    return discover_all(paths)[0]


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


def _run_checks(ctx: LintContext) -> list[Finding]:
    from costream_compiler.lint.rules import WHOLE_TASK_RULES

    found = [f for check in CHECKS for f in check(ctx)]
    if ctx.partial:
        found = [f for f in found if f.rule not in WHOLE_TASK_RULES]
    # the compiler refuses some of what the rules found (a scene check's CS114, a tool
    # not in the hand): its finding at a place a rule reported is the same problem
    ruled = {(f.file, f.line, f.column) for f in found if f.extra.get("from") != "compile"}
    out, seen = [], set()
    for f in found:
        key = (f.rule, f.file, f.line, f.column, f.message)
        if key in seen or (
            f.extra.get("from") == "compile" and (f.file, f.line, f.column) in ruled
        ):
            continue
        seen.add(key)
        out.append(f)
    return out


def lint_file(path: Path, compile: bool = True) -> tuple[list[Finding], bool, bool]:
    """Findings for one task file (before run-level filtering), whether it was unreadable
    and whether it was checked only in part (stages with schema errors dropped).

    File-level and inline suppressions written in the task file are applied here.
    """
    from costream_compiler.loader import load_task_yaml
    from costream_compiler.yaml_loader import load_yaml_text

    display = str(path)
    text = _read_or_none(path)
    partial = False
    task_yaml = None
    try:
        from costream_compiler.yaml_loader import read_text_checked

        source = read_text_checked(path, display, "task file")
        task_yaml = load_yaml_text(source, display)
        lt = load_task_yaml(path, source, task_yaml)
    except InputError as e:
        findings, unreadable = _from_input_error(e, display)
        if not unreadable and task_yaml is not None and text is not None:
            from costream_compiler.lint.salvage import restore_stage_index, salvage

            got = salvage(path, text, task_yaml, e)
            if got is not None:
                partial = True
                findings += _from_input_error(InputError(got.more), display)[0] if got.more else []
                if got.task is not None:
                    extra = _run_checks(LintContext(got.task, compile=False, partial=True))
                    for f in extra:
                        if f.file == display:
                            f.path = restore_stage_index(f.path, got.kept)
                    findings += extra
    else:
        findings = _run_checks(LintContext(lt, compile=compile))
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

    return [f for f in findings if keep(f)], unreadable, partial


def lint_paths(
    paths: Sequence[Path],
    ignore: Iterable[str] = (),
    select: Iterable[str] = (),
    compile: bool = True,
) -> LintResult:
    """Lint every task file under ``paths``; ``ignore``/``select`` filter rule IDs (CS000
    too: an unreadable file still makes the exit code 2); ``compile=False`` skips the
    compile (CS114-CS116 from the compiler; faster, but clean no longer means compiles)."""
    ign, sel = set(ignore), set(select)
    result = LintResult()
    tasks, result.skipped = discover_all(paths)
    for p in tasks:
        result.files.append(str(p))
        findings, unreadable, partial = lint_file(p, compile=compile)
        if unreadable:
            result.unreadable.append(str(p))
        if partial:
            result.partial.append(str(p))
        result.findings.extend(
            f for f in findings if f.rule not in ign and (not sel or f.rule in sel)
        )
    return result
