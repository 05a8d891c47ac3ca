"""Check a drafted task file as ``costream compile`` and ``costream verify`` would.

The candidate is written to a hidden temporary file beside the scene (a task names its
scene relative to its own folder, and a scene's mesh files are relative to it too), then:
the task loader (schema, scene, templates, cross references), the lint rules
(:func:`costream_compiler.lint.runner.lint_file`), the compiler
(:func:`costream_compiler.compiler.compile_loaded`: feasibility, reachability), and the
plan written to the run folder and loaded back with ``verify``'s checks
(:func:`costream_compiler.plan.load_verified_plan`). The temporary file is removed
whatever happens.

Every problem becomes one diagnostic in the located form of ``costream lint --format
json`` / ``costream compile --format json``: ``rule`` (a lint rule ID or the compiler's
error code), ``severity``, ``file``, ``line``, ``column``, ``path``, ``message``,
``choices``, ``suggestion``. Lint errors block; lint warnings are reported but do not.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from costream_compiler.errors import CostreamError, Diagnostic, InputError

#: what the model knows its file as (the diagnostics name this, not the temporary file)
TASK_DISPLAY = "task.yaml"


@dataclass
class CheckResult:
    """The outcome of one round's checks."""

    ok: bool
    stage: str  # "reply", "load", "lint", "compile", "verify" or "ok": how far it got
    diagnostics: list[dict[str, Any]] = field(default_factory=list)
    plan_sha256: str | None = None
    stages: list[str] = field(default_factory=list)

    def feedback(self) -> dict[str, Any]:
        """The JSON sent back to the model."""
        return {"ok": self.ok, "failed_at": self.stage, "diagnostics": self.diagnostics}


def diagnostic_json(d: Diagnostic, severity: str = "error") -> dict[str, Any]:
    """A compiler :class:`Diagnostic` in the lint JSON's field names."""
    j = d.as_json()
    return {
        "rule": j["code"],
        "severity": severity,
        "file": j["file"],
        "line": j["line"],
        "column": j["column"],
        "path": j["path"],
        "message": j["message"] + (f" (expected {j['expected']})" if j["expected"] else ""),
        "choices": j["choices"],
        "suggestion": j["suggestion"],
    }


def error_json(err: Exception) -> dict[str, Any]:
    """A non-located error (a plan check, an unexpected failure) as one diagnostic."""
    rule = getattr(err, "reason", None) or getattr(err, "code", None) or type(err).__name__
    return {
        "rule": str(rule),
        "severity": "error",
        "file": None,
        "line": None,
        "column": None,
        "path": None,
        "message": str(err),
        "choices": [],
        "suggestion": None,
    }


def _lint_json(finding: Any) -> dict[str, Any]:
    j = dict(finding.as_json())
    return {
        "rule": j.get("rule"),
        "severity": j.get("severity"),
        "file": j.get("file"),
        "line": j.get("line"),
        "column": j.get("column"),
        "path": j.get("path"),
        "message": j.get("message"),
        "choices": list(j.get("choices") or []),
        "suggestion": j.get("suggestion"),
    }


def _rename(diags: list[dict[str, Any]], tmp: str) -> list[dict[str, Any]]:
    """Name the model's file, not the temporary one, in every field that mentions it."""
    out = []
    for d in diags:
        out.append(
            {k: v.replace(tmp, TASK_DISPLAY) if isinstance(v, str) else v for k, v in d.items()}
        )
    return out


def check_task_text(text: str, scene_path: Path, plan_out: Path) -> CheckResult:
    """Load, lint, compile and verify ``text`` as a task file beside ``scene_path``;
    the plan goes to ``plan_out`` when it compiles."""
    scene_dir = Path(scene_path).resolve().parent
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=".costream-draft-", suffix=".task.yaml", dir=scene_dir
        )
    except OSError as e:
        raise InputError(
            Diagnostic(
                f"cannot write a candidate task beside the scene in {scene_dir}: {e.strerror}",
                code="unwritable",
            )
        ) from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        result = _check_file(tmp, plan_out)
    finally:
        tmp.unlink(missing_ok=True)
    result.diagnostics = _rename(result.diagnostics, str(tmp))
    return result


def _lint(lint_file: Any, path: Path) -> list[Any]:
    """The lint rules' findings; the compiler's own checks run after, once (a ``lint_file``
    that can run them too is asked not to)."""
    import inspect

    if "compile" in inspect.signature(lint_file).parameters:
        return list(lint_file(path, compile=False)[0])
    return list(lint_file(path)[0])


def _check_file(tmp: Path, plan_out: Path) -> CheckResult:
    from costream_compiler.compiler import compile_loaded
    from costream_compiler.lint.runner import lint_file
    from costream_compiler.loader import load_task
    from costream_compiler.plan import load_verified_plan, write_plan

    try:
        lt = load_task(tmp)
    except InputError as e:
        return CheckResult(False, "load", [diagnostic_json(d) for d in e.diagnostics])
    findings = _lint(lint_file, tmp)
    lint = [_lint_json(f) for f in findings]
    if any(d["severity"] == "error" for d in lint):
        return CheckResult(False, "lint", lint)
    try:
        plan = compile_loaded(lt, [])
    except InputError as e:
        return CheckResult(False, "compile", lint + [diagnostic_json(d) for d in e.diagnostics])
    except CostreamError as e:
        return CheckResult(False, "compile", [*lint, error_json(e)])
    write_plan(plan, plan_out)
    try:
        verified = load_verified_plan(plan_out)
    except CostreamError as e:
        return CheckResult(False, "verify", [*lint, error_json(e)])
    return CheckResult(True, "ok", lint, verified.plan_sha256, plan.stage_names())
