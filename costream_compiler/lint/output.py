"""Render lint results: text (ruff-style, with the source line), concise, JSON, GitHub
workflow commands, SARIF 2.1.0; per-rule statistics; the rule list.

Text, one block per finding (``concise``: the first line only)::

    examples/x/task.yaml:41:27: CS100 [error] stages[4].execution.controller_profile: ...
       |
    41 |       controller_profile: compliant_insertoin
       |                           ^^^^^^^^^^^^^^^^^^^
       = help: did you mean 'compliant_insertion'?

GitHub format, one line per finding (workflow-command syntax)::

    ::error file=examples/x/task.yaml,line=12,col=7,title=CS104::residual admitted on z ...

Property values escape ``%``, CR, LF, ``:`` and ``,``; the message escapes ``%``, CR, LF.

SARIF (``--format sarif``, for GitHub code scanning's ``upload-sarif``): one run whose
driver lists every rule, one result per finding, file URIs relative to the current folder
when inside it (else absolute ``file://`` URIs), columns counted in Unicode code points.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any, Literal
from urllib.parse import quote

from costream_compiler.errors import SourceLocation, source_snippet
from costream_compiler.lint.rules import RULES, Finding
from costream_compiler.lint.runner import LintResult

OutputFormat = Literal["text", "concise", "json", "github", "sarif"]
FORMATS: tuple[str, ...] = ("text", "concise", "json", "github", "sarif")

SARIF_SCHEMA_URI = "https://json.schemastore.org/sarif-2.1.0.json"
#: The base of relative artifact URIs: the folder ``costream lint`` ran in.
SRCROOT = "SRCROOT"


def _esc_data(s: str) -> str:
    return s.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _esc_prop(s: str) -> str:
    return _esc_data(s).replace(":", "%3A").replace(",", "%2C")


def _where(f: Finding) -> str:
    return str(SourceLocation(f.file, f.line, f.column))


def _hint(f: Finding) -> str | None:
    return f"did you mean '{f.suggestion}'?" if f.suggestion else None


def _headline(f: Finding) -> str:
    path = f" {f.path}:" if f.path else ""
    return f"{_where(f)}: {f.rule} [{f.severity}]{path} {f.message}"


def _notes(res: LintResult, brief: bool = False) -> list[str]:
    """Lines after the findings: files checked in part, unreadable ones the filter hides,
    YAML files of the folders that were not checked (``brief``: the unreadable only)."""
    out = [
        f"note: {f}: checked in part: stages with schema errors were left out of the "
        "stage-to-stage rules and the compile; fix them and lint again"
        for f in res.partial
        if not brief
    ]
    shown = {f.file for f in res.findings if f.rule == "CS000"}
    out += [
        f"note: {f}: unreadable (CS000, not selected); exit code 2"
        for f in res.unreadable
        if f not in shown
    ]
    out += [f"skipped {f}: {why}" for f, why in res.skipped if not brief]
    return out


def _summary(res: LintResult, notes: bool = True) -> str:
    n, m = len(res.findings), len(res.files)
    lead = _notes(res, brief=not notes)
    skipped = f"; {len(res.skipped)} YAML file{'s' * (len(res.skipped) != 1)} skipped" * bool(
        res.skipped
    )
    if n:
        return "\n".join(
            [
                *lead,
                f"Found {n} finding{'s' * (n != 1)} in {m} file{'s' * (m != 1)}{skipped}; "
                "`costream lint --explain RULE` explains a rule.",
            ]
        )
    if res.unreadable:
        return "\n".join(
            [
                *lead,
                f"No finding selected, but {len(res.unreadable)} "
                f"of {m} file{'s' * (m != 1)} unreadable{skipped}.",
            ]
        )
    return "\n".join([*lead, f"All checks passed ({m} file{'s' * (m != 1)}{skipped})."])


def format_text(res: LintResult) -> str:
    blocks = []
    for f in res.findings:
        snippet = source_snippet(f.location, _hint(f))
        blocks.append(_headline(f) + (f"\n{snippet}\n" if snippet else ""))
    return "\n".join([*blocks, _summary(res)])


def format_concise(res: LintResult) -> str:
    return "\n".join([*(_headline(f) for f in res.findings), _summary(res, notes=False)])


def format_json(res: LintResult) -> str:
    return json.dumps(
        {
            "ok": not res.findings and not res.unreadable,
            "files": res.files,
            "partial": res.partial,
            "unreadable": res.unreadable,
            "skipped": [{"file": f, "reason": why} for f, why in res.skipped],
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
        if f.suggestion:
            msg += f" (did you mean '{f.suggestion}'?)"
        lines.append(f"::{f.severity} {','.join(props)}::{_esc_data(msg)}")
    return "\n".join(lines)


def _artifact_uri(file: str) -> str:
    """``file`` relative to the current folder (posix, percent-encoded) when inside it,
    else an absolute ``file://`` URI; a name that is no path (a template) as given."""
    p = Path(file.split(" (expanded from ")[0])
    try:
        rel = p.resolve().relative_to(Path.cwd().resolve())
    except (ValueError, OSError):
        return p.resolve().as_uri() if p.is_absolute() or p.exists() else quote(p.as_posix())
    return quote(rel.as_posix())


def sarif_log(res: LintResult) -> dict[str, Any]:
    """The findings as a SARIF 2.1.0 log (a dict; :func:`format_sarif` is its JSON)."""
    from costream_compiler import __version__

    ids = list(RULES)
    rules = [
        {
            "id": r.id,
            "name": r.name,
            "shortDescription": {"text": r.summary},
            "fullDescription": {"text": r.explanation},
            "help": {"text": f"{r.explanation} (`costream lint --explain {r.id}`)"},
            "defaultConfiguration": {"level": r.severity},
        }
        for r in RULES.values()
    ]
    results = []
    for f in res.findings:
        text = f"{f.path}: {f.message}" if f.path else f.message
        if f.suggestion:
            text += f" (did you mean '{f.suggestion}'?)"
        uri = _artifact_uri(f.file)
        artifact = {"uri": uri} if ":" in uri else {"uri": uri, "uriBaseId": SRCROOT}
        phys: dict[str, Any] = {"artifactLocation": artifact}
        if f.line is not None and f.line >= 1:
            region: dict[str, Any] = {"startLine": f.line}
            if f.column is not None and f.column >= 1:
                region["startColumn"] = f.column
                if f.end_column is not None and f.end_column > f.column:
                    region["endColumn"] = f.end_column
            if f.source_line is not None:
                region["snippet"] = {"text": f.source_line}
            phys["region"] = region
        result: dict[str, Any] = {
            "ruleId": f.rule,
            "ruleIndex": ids.index(f.rule),
            "level": f.severity,
            "message": {"text": text},
            "locations": [{"physicalLocation": phys}],
        }
        if f.path:
            result["locations"][0]["logicalLocations"] = [
                {"fullyQualifiedName": f.path, "kind": "member"}
            ]
        results.append(result)
    return {
        "$schema": SARIF_SCHEMA_URI,
        "version": "2.1.0",
        "runs": [
            {
                "tool": {
                    "driver": {
                        "name": "costream-lint",
                        "version": __version__,
                        "semanticVersion": __version__,
                        "rules": rules,
                    }
                },
                "invocations": [
                    {
                        "executionSuccessful": not res.unreadable,
                        "exitCode": res.exit_code,
                    }
                ],
                "originalUriBaseIds": {SRCROOT: {"uri": Path.cwd().resolve().as_uri() + "/"}},
                "columnKind": "unicodeCodePoints",
                "results": results,
            }
        ],
    }


def format_sarif(res: LintResult) -> str:
    return json.dumps(sarif_log(res), indent=2)


def render(res: LintResult, fmt: OutputFormat) -> str:
    return {
        "text": format_text,
        "concise": format_concise,
        "json": format_json,
        "github": format_github,
        "sarif": format_sarif,
    }[fmt](res)


def statistics(res: LintResult) -> list[dict[str, Any]]:
    """Findings per rule, most first (then by ID), as ruff's ``--statistics``."""
    counts = Counter(f.rule for f in res.findings)
    return [
        {"rule": r, "name": RULES[r].name, "severity": RULES[r].severity, "count": n}
        for r, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    ]


def render_statistics(res: LintResult, fmt: OutputFormat) -> str:
    """``--statistics``: a JSON list for ``--format json``, else one line per rule."""
    stats = statistics(res)
    if fmt == "json":
        return json.dumps(stats, indent=2)
    width = max((len(str(s["count"])) for s in stats), default=1)
    lines = [f"{s['count']:>{width}}\t{s['rule']}\t[{s['severity']}]\t{s['name']}" for s in stats]
    return "\n".join([*lines, _summary(res)])


def list_rules(fmt: OutputFormat = "text") -> str:
    """``--list-rules``: every rule's ID, name, severity and summary."""
    if fmt == "json":
        return json.dumps(
            [
                {"rule": r.id, "name": r.name, "severity": r.severity, "summary": r.summary}
                for r in RULES.values()
            ],
            indent=2,
        )
    w = max(len(r.name) for r in RULES.values())
    return "\n".join(f"{r.id}  {r.name:<{w}}  {r.severity:<7}  {r.summary}" for r in RULES.values())


def explain_rule(rule_id: str) -> str:
    """The long explanation of a rule. Raises KeyError for an unknown ID."""
    r = RULES[rule_id.upper()]
    return f"{r.id} ({r.name}, {r.severity}): {r.summary}\n\n{r.explanation}"


__all__ = [
    "FORMATS",
    "OutputFormat",
    "explain_rule",
    "format_sarif",
    "list_rules",
    "render",
    "render_statistics",
    "sarif_log",
    "statistics",
]
