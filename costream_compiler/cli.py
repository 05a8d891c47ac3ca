"""The ``costream`` command line.

Exit codes: 0 ok, 1 task/run failed (or lint findings), 2 invalid input. Heavy modules
(pydantic models, casadi, mujoco) are imported inside the commands that need them so
``costream --help`` stays fast.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

app = typer.Typer(
    name="costream",
    help="CoStream: compile YAML task specs into frozen control plans and run them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _fail(err: Exception, fmt: str = "text") -> None:
    """Print a CostreamError the way the user asked and exit with its code."""
    from costream_compiler.errors import CostreamError, InputError

    code = getattr(err, "exit_code", 2) if isinstance(err, CostreamError) else 2
    if fmt == "json":
        if isinstance(err, InputError):
            out = {"ok": False, "errors": [d.as_json() for d in err.diagnostics]}
        else:
            out = {
                "ok": False,
                "errors": [{"code": getattr(err, "reason", "error"), "message": str(err)}],
            }
        typer.echo(json.dumps(out, indent=2))
    else:
        typer.echo(f"error: {err}" if "\n" not in str(err) else f"error:\n{err}", err=True)
    raise typer.Exit(code)


@app.command()
def compile(
    task: Annotated[Path, typer.Argument(help="task YAML file")],
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            help="plan file to write",
        ),
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help="error format: text or json")] = "text",
) -> None:
    """Validate, ground, resolve and freeze TASK into a plan (default: plan.json beside it)."""
    from costream_compiler.compiler import compile_task
    from costream_compiler.errors import CostreamError
    from costream_compiler.plan import write_plan

    out = output or task.with_name("plan.json")
    try:
        plan = compile_task(task)
    except CostreamError as e:
        _fail(e, fmt)
    write_plan(plan, out)
    if fmt == "json":
        typer.echo(
            json.dumps(
                {
                    "ok": True,
                    "plan": str(out),
                    "plan_sha256": plan["plan_sha256"],
                    "stages": [s["name"] for s in plan["stages"]],
                }
            )
        )
    else:
        typer.echo(
            f"compiled {task} -> {out} ({len(plan['stages'])} stages, "
            f"sha256 {plan['plan_sha256'][:12]})"
        )


@app.command()
def verify(plan: Annotated[Path, typer.Argument(help="plan JSON file")]) -> None:
    """Check a plan's hash, schema version and platform calibration."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.plan import load_verified_plan

    try:
        p = load_verified_plan(plan)
    except CostreamError as e:
        _fail(e)
    typer.echo(
        f"{plan}: ok (schema {p['schema_version']}, platform {p['platform']['id']}, "
        f"sha256 {p['plan_sha256'][:12]})"
    )


@app.command()
def schema(
    name: Annotated[str, typer.Argument(help="task, scene, stage or all")] = "task",
    out_dir: Annotated[
        Path | None,
        typer.Option(
            "--out-dir",
            help="write <name>.schema.json files",
        ),
    ] = None,
) -> None:
    """Print (or write) the JSON Schemas of the spec files."""
    from costream_compiler.json_schemas import SCHEMAS, schema_text

    names = list(SCHEMAS) if name == "all" else [name]
    for n in names:
        if n not in SCHEMAS:
            typer.echo(
                f"error: unknown schema '{n}'; valid choices: all, {', '.join(SCHEMAS)}", err=True
            )
            raise typer.Exit(2)
    if out_dir is None:
        for n in names:
            typer.echo(schema_text(n), nl=False)
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    for n in names:
        (out_dir / f"{n}.schema.json").write_text(schema_text(n), encoding="utf-8")
        typer.echo(f"wrote {out_dir / f'{n}.schema.json'}")


@app.command()
def profiles(
    platform: Annotated[str, typer.Option(help="platform calibration to resolve")] = "franka_panda",
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """List controller and guard profiles with their resolved numbers."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.explain import resolved_profiles

    try:
        data = resolved_profiles(platform)
    except CostreamError as e:
        _fail(e)
    if as_json:
        typer.echo(json.dumps(data, indent=2, sort_keys=True))
        return
    from costream_compiler.explain import format_profiles

    typer.echo(format_profiles(data))


@app.command()
def explain(
    plan: Annotated[Path, typer.Argument(help="plan JSON file")],
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable output")] = False,
) -> None:
    """Describe each stage of a plan: frames, anchor, motion, gains, guards, recovery."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.explain import explain_plan, stage_summaries
    from costream_compiler.plan import load_verified_plan

    try:
        p = load_verified_plan(plan)
    except CostreamError as e:
        _fail(e)
    if as_json:
        typer.echo(json.dumps(stage_summaries(p), indent=2))
    else:
        typer.echo(explain_plan(p))


@app.command()
def run(
    plan: Annotated[Path, typer.Argument(help="plan JSON file")],
    sim: Annotated[bool, typer.Option("--sim", help="run in the MuJoCo simulation")] = False,
    seed: Annotated[int, typer.Option(help="seed for noise and perturbations")] = 0,
    out: Annotated[Optional[Path], typer.Option("--out", help="run folder")] = None,  # noqa: UP045
    viewer: Annotated[bool, typer.Option("--viewer", help="open the MuJoCo viewer")] = False,
    perturb: Annotated[
        str | None,
        typer.Option(help="e.g. rotate:10deg@insert+0.5s"),
    ] = None,
    ablate: Annotated[
        str | None,
        typer.Option(help="'reactive' removes the tactile residual and the force loop"),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="summary only")] = False,
    displace: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(help="sim what-if: move an object in the world only, OBJECT:dx,dy,dz (m)"),
    ] = None,
    tick: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(help="control tick: 'compiled' (C, the default when built) or 'python'"),
    ] = None,
) -> None:
    """Execute a verified plan (in simulation with --sim) and judge success in the world."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.plan import load_verified_plan

    if not sim:
        typer.echo(
            "error: only --sim is available on this machine (no robot connection); pass --sim",
            err=True,
        )
        raise typer.Exit(2)
    try:
        p = load_verified_plan(plan)
    except CostreamError as e:
        _fail(e)
    from costream_runtime.run import RunOptions, check_perturbation, run_plan_sim

    try:
        opts = RunOptions(
            seed=seed,
            out_dir=out,
            viewer=viewer,
            perturb=perturb,
            ablate=ablate,
            verbose=not quiet,
            displace=displace,
            tick=tick,
        )
        check_perturbation(p, opts)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    summary = run_plan_sim(p, opts, echo=typer.echo)
    raise typer.Exit(0 if summary["task_success"] else 1)


@app.command(name="eval")
def eval_tasks(
    paths: Annotated[list[Path], typer.Argument(help="task files or folders of examples")],
    trials: Annotated[
        int, typer.Option(min=1, help="randomised trials per task and condition")
    ] = 15,
    conditions: Annotated[
        str, typer.Option(help="comma-separated: full, ablate-reactive, open-loop")
    ] = "full",
    perturb: Annotated[Optional[str], typer.Option(help="as for run")] = None,  # noqa: UP045
    ablate: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(help="'reactive': the same as --conditions ablate-reactive"),
    ] = None,
    jobs: Annotated[
        int, typer.Option(min=1, help="trials run at once, in worker processes (seeded alike)")
    ] = 1,
    out: Annotated[
        Path, typer.Option("--out", help="output folder: trials.jsonl, table.md, table.json")
    ] = Path("evals/latest"),
    resume: Annotated[
        bool, typer.Option("--resume", help="skip trials already in OUT/trials.jsonl")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the table as JSON")] = False,
) -> None:
    """Randomised trials: per trial draw a true world, perceive it, compile from the
    perception, run against the truth and judge it; tabulate successes with 95 % intervals."""
    from costream_runtime.evaluation.cli_support import prepare_eval, run_eval

    try:
        spec = prepare_eval(paths, trials, conditions, perturb, ablate)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    table = run_eval(spec, out, jobs, resume, as_json, echo=typer.echo)
    if as_json:
        typer.echo(json.dumps(table, indent=2))


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="run folder written by costream run")],
) -> None:
    """Plot force and pose error against time with stage boundaries and guard events."""
    from costream_runtime.report import make_report

    try:
        files = make_report(run_dir)
    except FileNotFoundError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    for f in files:
        typer.echo(f"wrote {f}")


from costream_compiler import cli_spec_tools  # noqa: E402,F401  (registers lint, prompt)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:  # pragma: no cover
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    main()
