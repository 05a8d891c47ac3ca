"""``costream templates [NAME]`` and two small helpers of ``compile`` and ``run``.

``costream templates`` lists the stage templates (``templates/*.yaml.j2``) with their
descriptions; ``costream templates NAME`` prints one template's parameters — type,
default (or "required") and meaning — from the ``params:`` header of its file, and a
``template:`` call to copy into a task. Registered on the main app by
``costream_compiler.cli`` importing this module; no heavy import at start-up.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from costream_compiler.cli import app

if TYPE_CHECKING:
    from costream_compiler.loader import LoadedTask

#: where ``costream run`` writes without ``--out``: ``runs/NAME/`` (``runs/`` is git-ignored)
DEFAULT_RUN_DIR = Path("runs")

#: what each parameter type takes, for the reader of ``costream templates NAME``
TYPE_MEANING = {
    "object": "an object id of the scene",
    "grasp": "<object>.<grasp id>",
    "affordance": "<object>.<affordance id>",
    "frame": "world, a scene frame, an object or <object>.<grasp|affordance>",
    "length_m": "a length in metres",
    "region_m": "[x, y] in metres",
    "controller_profile": "a controller profile (costream profiles)",
    "guard_profile": "a guard profile (costream profiles)",
    "speed": "slow, medium or fast",
    "residual_bounds": "none, tight, medium or loose",
    "search": "none, spiral or wiggle",
    "recovery_action": "a recovery action",
}


def default_run_dir(plan: Path) -> Path:
    """``runs/drill_insertion`` for ``runs/drill_insertion.plan.json`` (or ``x/NAME.json``)."""
    name = Path(plan).name
    for suffix in (".plan.json", ".json"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    return DEFAULT_RUN_DIR / (name or "run")


def with_platform(lt: LoadedTask, platform: str | None) -> LoadedTask:
    """``lt`` compiled for ``platform`` instead of its own (``compile --platform``);
    an unknown platform is an InputError listing the valid ones."""
    if platform is None or platform == lt.task.platform:
        return lt
    import dataclasses

    from costream_compiler.errors import Diagnostic, InputError
    from costream_compiler.profiles import available_platforms

    names = available_platforms()
    if platform not in names:
        raise InputError(
            Diagnostic(
                f"--platform: unknown platform '{platform}'",
                choices=names,
                code="unknown-platform",
                given=platform,
            )
        )
    return dataclasses.replace(lt, task=lt.task.model_copy(update={"platform": platform}))


def _info_json(name: str) -> dict[str, Any]:
    from costream_compiler.templates import template_info

    info = template_info(name)
    return {
        "name": info.name,
        "file": info.source_name,
        "description": info.description,
        "params": [
            {
                "name": p.name,
                "type": p.type,
                "required": p.required,
                "default": p.default,
                "doc": p.doc,
            }
            for p in info.params.values()
        ],
    }


def _example(info: dict[str, Any]) -> str:
    lines = ["template:", f"  name: {info['name']}", "  params:"]
    for p in info["params"]:
        if p["required"]:
            lines.append(f"    {p['name']}: ...  # {p['type']}")
    return "\n".join(lines)


def format_template(name: str) -> str:
    """One template's description, parameters and a call to copy, as text."""
    info = _info_json(name)
    out = [f"{info['name']} ({info['file']})", ""]
    out += [*textwrap.wrap(info["description"], 88), "", "Parameters:"]
    w = max((len(p["name"]) for p in info["params"]), default=4)
    for p in info["params"]:
        default = "required" if p["required"] else f"default {json.dumps(p['default'])}"
        out.append(
            f"  {p['name']:<{w}}  {p['type']} ({TYPE_MEANING.get(p['type'], '')}), {default}"
        )
        out += textwrap.wrap(p["doc"], 84, initial_indent=" " * (w + 4),
                             subsequent_indent=" " * (w + 4))  # fmt: skip
    out += ["", "In a task file:", textwrap.indent(_example(info), "  ")]
    return "\n".join(out)


def format_template_list() -> str:
    from costream_compiler.templates import available_templates, template_info

    names = available_templates()
    w = max(len(n) for n in names)
    rows = []
    for n in names:
        desc = template_info(n).description.split(". ")[0].rstrip(".")
        rows.append(f"{n:<{w}}  {textwrap.shorten(desc, 96 - w, placeholder=' …')}")
    return "\n".join([*rows, "", "`costream templates NAME` prints a template's parameters."])


@app.command()
def templates(
    name: Annotated[str | None, typer.Argument(help="a template: print its parameters")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """List the stage templates, or print one template's parameters (type, default, meaning)."""
    from costream_compiler.templates import available_templates

    names = available_templates()
    if name is None:
        if as_json:
            typer.echo(json.dumps([_info_json(n) for n in names], indent=2))
        else:
            typer.echo(format_template_list())
        return
    if name not in names:
        from costream_compiler.errors import suggest

        hint = suggest(name, names)
        typer.echo(
            f"error: unknown template '{name}'; valid choices: {', '.join(names)}"
            + (f"; did you mean '{hint}'?" if hint else ""),
            err=True,
        )
        raise typer.Exit(2)
    typer.echo(json.dumps(_info_json(name), indent=2) if as_json else format_template(name))
