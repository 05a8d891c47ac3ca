"""``costream family generate`` and the ``--family`` side of ``costream eval``.

Registered on the main app by ``costream_compiler.cli`` importing this module.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from costream_compiler.cli import app
from costream_compiler.cli_style import use_clean_help

SEED_HELP = (
    "generator seed: published tables use seeds from 10000 up (never used while debugging); "
    "debug on 0-999"
)

family_app = typer.Typer(
    help="Procedurally generated task families: draw ordinary task folders from a "
    "family description (families/*.yaml).",
    no_args_is_help=True,
)
app.add_typer(family_app, name="family")


@family_app.command()
def generate(
    description: Annotated[Path, typer.Argument(help="family description (families/*.yaml)")],
    out: Annotated[
        Path, typer.Option("-o", "--out", help="new (or empty) folder for the task folders")
    ],
    seed: Annotated[int, typer.Option(min=0, help=SEED_HELP)] = 0,
    tasks: Annotated[int, typer.Option(min=1, help="variants to draw")] = 12,
) -> None:
    """Draw TASKS variants: OUT/<family>_<i>/{task,scene}.yaml and OUT/family.json.

    Deterministic per seed; variant i is the same whatever --tasks is.

    Seeds: published tables use 10000 and up, never used while debugging; debug on 0-999.
    """
    from costream_compiler.errors import InputError
    from costream_compiler.families.generate import generate_set

    try:
        manifest = generate_set(description, seed, tasks, out)
    except InputError as e:
        typer.echo(f"error: {e.render_full()}", err=True)
        raise typer.Exit(2) from None
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    typer.echo(f"wrote {tasks} task folders into {out} and {manifest}")


use_clean_help(family_app)


def eval_family(
    family: Path,
    paths: list[Path] | None,
    tasks: int | None,
    seed: int | None,
    opts: dict[str, Any],
) -> None:
    """``costream eval --family``: what :func:`costream_compiler.cli.eval_tasks` runs."""
    from costream_compiler.errors import InputError
    from costream_compiler.evaluation.cli_support import prepare_eval, run_eval
    from costream_compiler.evaluation.ray_backend import RayUnavailableError, check_ray_option
    from costream_compiler.evaluation.runner import parse_conditions
    from costream_compiler.families.evaluate import class_table, generate_into, write_class_table

    out: Path = opts["out"]
    try:
        if paths:
            raise ValueError("give task paths or --family, not both")
        target = check_ray_option(opts["ray"]) if opts["ray"] is not None else None
        conds = parse_conditions("ablate-reactive" if opts["ablate"] else opts["conditions"])
        fs = generate_into(family, 0 if seed is None else seed, tasks or 24, out, opts["resume"])
        spec = None
        if fs.compiled:
            spec = prepare_eval(
                fs.compiled, opts["trials"], opts["conditions"], opts["perturb"], opts["ablate"]
            )
            spec.run_folders = opts["html"]
    except InputError as e:
        typer.echo(f"error: {e.render_full()}", err=True)
        raise typer.Exit(2) from None
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    quiet = opts["json"]
    if not quiet:
        typer.echo(
            f"family {fs.manifest['family']}: {fs.manifest['tasks']} variants drawn with seed "
            f"{fs.manifest['seed']} ({fs.manifest['seed_use']}) into {out / 'tasks'}; "
            f"{len(fs.compiled)} compiled, {len(fs.refused)} refused"
        )
    records: list[dict[str, Any]] = []
    if spec is not None:
        try:
            run_eval(
                spec,
                out,
                opts["jobs"],
                opts["resume"],
                quiet,
                echo=typer.echo,
                ray=target,
                progress=False if opts["quiet"] else None,
            )
        except RayUnavailableError as e:
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(2) from None
        from costream_compiler.evaluation.runner import read_done

        wanted = {(t.key) for t in spec.work()}
        records = [r for k, r in sorted(read_done(out / "trials.jsonl").items()) if k in wanted]
    table = class_table(fs, records, conds, opts["trials"])
    md = write_class_table(out, table)
    if opts["html"] and spec is not None:
        from costream_compiler.evaluation.html_report import write_eval_html
        from costream_compiler.families.evaluate import class_table_html

        typer.echo(f"wrote {write_eval_html(out, extra=class_table_html(table))}", err=quiet)
    if quiet:
        typer.echo(json.dumps(table, indent=2))
    else:
        typer.echo("")
        typer.echo(md.rstrip())
        typer.echo(f"wrote {out / 'family_table.md'}, {out / 'family_table.json'}")
