"""CLI commands for spec tooling (``costream lint``, ``costream prompt``).

Registered on the main app by ``costream_compiler.cli`` importing this module. Heavy
imports (pydantic models, jinja2) happen inside the commands so ``costream --help``
stays fast.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from costream_compiler.cli import app


class LintFormat(StrEnum):
    """``costream lint --format``: text shows each finding's source line (concise: one
    line each); github: workflow commands; sarif: SARIF 2.1.0 for code scanning."""

    text = "text"
    concise = "concise"
    json = "json"
    github = "github"
    sarif = "sarif"


def _split_ids(values: list[str] | None) -> list[str]:
    return [x.strip().upper() for v in values or [] for x in v.split(",") if x.strip()]


def _did_you_mean(given: list[str], choices: list[str]) -> str:
    from costream_compiler.lint.rules import suggest_rule

    hints = [f"'{s}'" for g in given if (s := suggest_rule(g, choices))]
    return f"; did you mean {' or '.join(hints)}?" if hints else ""


@app.command()
def lint(
    paths: Annotated[
        list[Path] | None,
        typer.Argument(
            help="task files or folders (folders: every YAML file that is a task; the "
            "others are listed as skipped)"
        ),
    ] = None,
    fmt: Annotated[
        LintFormat, typer.Option("--format", help="output format (sarif: GitHub code scanning)")
    ] = LintFormat.text,
    explain: Annotated[
        str | None,
        typer.Option("--explain", help="print the long explanation of a rule ID and exit"),
    ] = None,
    ignore: Annotated[
        list[str] | None,
        typer.Option("--ignore", help="rule IDs to skip (repeat or comma-separate)"),
    ] = None,
    select: Annotated[
        list[str] | None,
        typer.Option("--select", help="only these rule IDs (repeat or comma-separate)"),
    ] = None,
    list_rules: Annotated[
        bool, typer.Option("--list-rules", help="list every rule (ID, name, severity) and exit")
    ] = False,
    statistics: Annotated[
        bool, typer.Option("--statistics", help="count the findings per rule instead")
    ] = False,
    no_compile: Annotated[
        bool,
        typer.Option(
            "--no-compile",
            help="skip compiling (faster; a clean result then no longer means it compiles)",
        ),
    ] = False,
) -> None:
    """Check task specs: schema, semantic rules and what compile refuses.

    Exit 0 clean, 1 findings, 2 unreadable. A file that lints clean compiles.
    """
    from costream_compiler.lint.rules import RULES

    fmt = LintFormat(fmt)
    if list_rules:
        from costream_compiler.lint.output import list_rules as rule_table

        typer.echo(rule_table("json" if fmt is LintFormat.json else "text"))
        return
    if explain is not None:
        from costream_compiler.lint.output import explain_rule

        try:
            typer.echo(explain_rule(explain))
        except KeyError:
            typer.echo(
                f"error: unknown rule '{explain}'; valid choices: {', '.join(RULES)}"
                + _did_you_mean([explain.upper()], list(RULES)),
                err=True,
            )
            raise typer.Exit(2) from None
        return
    unknown = [r for r in _split_ids(ignore) + _split_ids(select) if r not in RULES]
    if unknown:
        typer.echo(
            f"error: unknown rule(s) {', '.join(unknown)}; valid choices: {', '.join(RULES)}"
            + _did_you_mean(unknown, list(RULES)),
            err=True,
        )
        raise typer.Exit(2)
    if not paths:
        typer.echo("error: give at least one task file or folder (or --explain RULE)", err=True)
        raise typer.Exit(2)
    from costream_compiler.lint.output import render, render_statistics
    from costream_compiler.lint.runner import lint_paths

    res = lint_paths(
        paths, ignore=_split_ids(ignore), select=_split_ids(select), compile=not no_compile
    )
    out = (render_statistics if statistics else render)(res, fmt.value)  # type: ignore[operator]
    if out:
        typer.echo(out)
    raise typer.Exit(res.exit_code)


@app.command()
def prompt(
    instruction: Annotated[str, typer.Argument(help="what the robot should do")],
    scene: Annotated[Path, typer.Option("--scene", help="Scene Summary YAML file")],
    platform: Annotated[str, typer.Option(help="platform calibration")] = "franka_panda",
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            help="write the prompt here",
        ),
    ] = None,
) -> None:
    """Render the LLM prompt that asks for a task file for INSTRUCTION in SCENE."""
    from costream_compiler.cli import _fail
    from costream_compiler.errors import CostreamError
    from costream_compiler.prompt import render_prompt
    from costream_plan.safe_io import SafeIOError, check_output_path, write_text_atomic
    from costream_plan.text import escape_controls

    instruction = escape_controls(instruction)  # no raw terminal escapes in the prompt (#35)
    try:
        if output is not None:
            check_output_path(output, what="prompt file")
            if output.exists() and scene.exists() and output.samefile(scene):
                raise SafeIOError(output, "is the scene file; refusing to overwrite it")
        text = render_prompt(instruction, scene, platform=platform)
        if output is not None:
            write_text_atomic(output, text, what="prompt file")
    except (CostreamError, SafeIOError) as e:
        _fail(e)
    from costream_compiler.prompt import estimate_tokens

    size = f"{len(text)} characters, about {estimate_tokens(text)} tokens (characters / 4)"
    if output is None:
        typer.echo(text, nl=False)
        typer.echo(f"prompt: {size}", err=True)
    else:
        typer.echo(f"wrote {output} ({size})")
