"""Render lint results as human text, JSON, or GitHub workflow commands.

GitHub format, one line per finding (workflow-command syntax)::

    ::error file=examples/x/task.yaml,line=12,col=7,title=CS104::residual admitted on z ...

Property values escape ``%``, CR, LF, ``:`` and ``,``; the message escapes ``%``, CR, LF.
"""

from __future__ import annotations

import json
from typing import Literal

from costream_compiler.errors import SourceLocation
from costream_compiler.lint.rules import RULES, Finding
from costream_compiler.lint.runner import LintResult

OutputFormat = Literal["text", "json", "github"]


def _esc_data(s: str) -> str:
    return s.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _esc_prop(s: str) -> str:
    return _esc_data(s).replace(":", "%3A").replace(",", "%2C")


def _where(f: Finding) -> str:
    return str(SourceLocation(f.file, f.line, f.column))


def format_text(res: LintResult) -> str:
    lines = []
    for f in res.findings:
        path = f" {f.path}:" if f.path else ""
        lines.append(f"{_where(f)}: {f.rule} [{f.severity}]{path} {f.message}")
    n, m = len(res.findings), len(res.files)
    if n:
        lines.append(
            f"Found {n} finding{'s' * (n != 1)} in {m} file{'s' * (m != 1)}; "
            "`costream lint --explain RULE` explains a rule."
        )
    else:
        lines.append(f"All checks passed ({m} file{'s' * (m != 1)}).")
    return "\n".join(lines)


def format_json(res: LintResult) -> str:
    return json.dumps(
        {
            "ok": not res.findings and not res.unreadable,
            "files": res.files,
            "findings": [f.as_json() for f in res.findings],
        },
        indent=2,
    )


def format_github(res: LintResult) -> str:
    lines = []
    for f in res.findings:
        props = [f"file={_esc_prop(f.file)}"]
        if f.line is not None:
            props.append(f"line={f.line}")
            if f.column is not None:
                props.append(f"col={f.column}")
        props.append(f"title={_esc_prop(f.rule)}")
        msg = f"{f.path}: {f.message}" if f.path else f.message
        lines.append(f"::{f.severity} {','.join(props)}::{_esc_data(msg)}")
    return "\n".join(lines)


def render(res: LintResult, fmt: OutputFormat) -> str:
    return {"text": format_text, "json": format_json, "github": format_github}[fmt](res)


def explain_rule(rule_id: str) -> str:
    """The long explanation of a rule. Raises KeyError for an unknown ID."""
    r = RULES[rule_id.upper()]
    return f"{r.id} ({r.name}, {r.severity}): {r.summary}\n\n{r.explanation}"
