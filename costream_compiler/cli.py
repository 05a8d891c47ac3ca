"""The ``costream`` command line.

Exit codes: 0 ok, 1 task/run failed (or lint findings), 2 invalid input, 3 internal error
(one line from :func:`main`; ``COSTREAM_DEBUG=1`` shows the traceback). Heavy modules
(pydantic models, casadi, mujoco) are imported inside the commands that need them so
``costream --help`` stays fast.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Optional

import typer

from costream_compiler.cli_style import CleanGroup, use_clean_help

app = typer.Typer(
    name="costream",
    help="CoStream: compile YAML task specs into frozen control plans and run them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # plain click help, no Rich: `costream --help` starts in about half the time (Rich's
    # renderer is most of it) and no markup eats "[franka]" in a help text
    rich_markup_mode=None,
    cls=CleanGroup,
)


class ErrorFormat(StrEnum):
    """How ``compile`` reports errors: text (with the source line) or JSON (for an LLM)."""

    text = "text"
    json = "json"


class SchemaName(StrEnum):
    """The schemas ``costream schema`` prints (``json_schemas.SCHEMAS`` plus ``all``)."""

    task = "task"
    scene = "scene"
    stage = "stage"
    plan = "plan"
    all = "all"


#: Where ``costream compile`` writes without ``-o``: ``runs/NAME.plan.json`` in the current
#: folder (as ``make demo`` does; ``runs/`` is git-ignored), never beside the task's sources.
DEFAULT_PLAN_DIR = Path("runs")
#: Bounds on ``eval``'s counts, checked before any work (a sweep of 10**21 trials never ends).
MAX_TRIALS = 10_000
MAX_JOBS = 1024
#: What ``eval`` writes into its --out folder.
EVAL_FILES = ("trials.jsonl", "table.md", "table.json", "report.html")


def default_plan_path(task: Path) -> Path:
    """``runs/drill_insertion.plan.json`` for ``examples/drill_insertion/task.yaml``
    (``task.yaml`` is named after its folder, ``NAME.task.yaml`` / ``NAME.yaml`` after NAME)."""
    if task.name == "task.yaml":
        name = task.resolve().parent.name or "task"
    else:
        name = task.name.removesuffix(".yaml").removesuffix(".yml").removesuffix(".task")
    return DEFAULT_PLAN_DIR / f"{name}.plan.json"


def _version(value: bool) -> None:
    if value:
        from costream_compiler import __version__

        typer.echo(f"costream {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main_options(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_version,
            is_eager=True,
            help="Print the version and exit.",
        ),
    ] = False,
) -> None:
    """CoStream: compile YAML task specs into frozen control plans and run them."""


def _fail(err: Exception, fmt: str = "text") -> None:
    """Print a CostreamError the way the user asked and exit with its code."""
    from costream_compiler.errors import CostreamError, InputError
    from costream_plan.text import safe_message  # long values cut, controls escaped (#35)

    code = getattr(err, "exit_code", 2) if isinstance(err, CostreamError) else 2
    if fmt == "json":
        from costream_plan.safe_io import SafeIOError

        if isinstance(err, InputError):
            out = {"ok": False, "errors": [d.as_json() for d in err.diagnostics]}
        elif isinstance(err, SafeIOError):  # the same fields as a Diagnostic
            e = {"code": err.code, "message": err.message, "file": err.path}
            e |= {"line": err.line, "column": err.column, "path": None}
            out = {
                "ok": False,
                "errors": [e | {"expected": None, "choices": [], "suggestion": None}],
            }
        else:
            code = getattr(err, "reason", None) or getattr(err, "code", "error")
            out = {"ok": False, "errors": [{"code": code, "message": str(err)}]}
        typer.echo(json.dumps(out, indent=2))
    elif isinstance(err, InputError):  # each with its source line, caret and suggestion
        for d in err.diagnostics:
            typer.echo(safe_message(f"error: {d.render_full()}"), err=True)
    else:
        text = f"error: {err}" if "\n" not in str(err) else f"error:\n{err}"
        typer.echo(safe_message(text), err=True)
    raise typer.Exit(code)


def _refuse_overwriting_inputs(out: Path, task: Path, sources: Iterable[str]) -> None:
    """Refuse an output path that is one of the task's own input files (``-o task.yaml``)."""
    import os

    from costream_plan.safe_io import SafeIOError

    if not out.exists():
        return
    for name in sources:
        src = task.parent / name
        if src.exists() and os.path.samefile(out, src):
            raise SafeIOError(
                out, f"is the task's input {name}; refusing to overwrite it with the plan"
            )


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
    fmt: Annotated[
        ErrorFormat, typer.Option("--format", help="error format (json: for an LLM repair round)")
    ] = ErrorFormat.text,
    sign: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--sign", help="Ed25519 private key: also write PLAN.sig (costream keygen)"),
    ] = None,
    platform: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(
            "--platform",
            metavar="NAME",
            help="compile for this platform instead of the task's `platform:` "
            "(profiles/platforms/NAME.yaml, e.g. franka_fr3)",
        ),
    ] = None,
) -> None:
    """Validate, ground, resolve and freeze TASK into a plan.

    Without -o: runs/NAME.plan.json in the current folder, never beside the task's sources.
    """
    from costream_compiler.compiler import compile_loaded
    from costream_compiler.errors import CostreamError
    from costream_compiler.loader import load_task
    from costream_compiler.plan import write_plan
    from costream_plan.safe_io import SafeIOError, check_output_path, write_text_atomic

    fmt = ErrorFormat(fmt).value
    out = output or default_plan_path(task)
    make_dir = output is None and not out.parent.is_dir()
    try:
        # a bad -o fails before the work, not after (runs/ is made only once it compiled)
        check_output_path(out.parent if make_dir else out, what="plan file")
        if sign is not None and not make_dir:  # PLAN.sig too: a failed compile writes nothing
            from costream_plan.signing import signature_path

            check_output_path(signature_path(out), what="signature file")
        notes: list[str] = []  # what the compiler changed in the scene as written
        from costream_compiler.cli_templates import with_platform

        plan = compile_loaded(with_platform(load_task(task), platform), notes)
        sig_text = None
        if sign is not None:
            from costream_plan.signing import sign_plan

            sig_text = sign_plan(plan.plan_sha256, sign)
        _refuse_overwriting_inputs(out, task, plan.sources)
        if make_dir:
            try:
                out.parent.mkdir()
            except OSError as e:
                raise SafeIOError(out.parent, f"cannot create the folder: {e.strerror}") from None
        write_plan(plan, out)
        if sig_text is not None:
            from costream_plan.signing import signature_path

            write_text_atomic(signature_path(out), sig_text, what="signature file")
    except (CostreamError, SafeIOError) as e:
        _fail(e, fmt)
    if fmt != "json":
        for note in notes:
            typer.echo(f"note: {note}", err=True)
    if fmt == "json":
        typer.echo(
            json.dumps(
                {
                    "ok": True,
                    "plan": str(out),
                    "plan_sha256": plan.plan_sha256,
                    "stages": plan.stage_names(),
                }
            )
        )
    else:
        signed = f", signed -> {out}.sig" if sig_text is not None else ""
        typer.echo(
            f"compiled {task} -> {out} ({len(plan.stages)} stages, "
            f"sha256 {plan.plan_sha256[:12]}{signed})"
        )


_REQUIRE_SIGNATURE = typer.Option(
    "--require-signature",
    help="Ed25519 public key (PEM): refuse the plan unless PLAN.sig is its valid signature",
)


@app.command()
def verify(
    plan: Annotated[Path, typer.Argument(help="plan JSON file")],
    require_signature: Annotated[Optional[Path], _REQUIRE_SIGNATURE] = None,  # noqa: UP045
    task: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--task", help="recompile this task file and require the same plan hash"),
    ] = None,
) -> None:
    """Check a plan as `run` does: hash, structure, envelope, content, calibration, signature."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.plan import load_verified_plan
    from costream_compiler.plan_policy import check_reproduced, enforce_signature_policy

    try:
        p = load_verified_plan(plan, public_key=require_signature)
        enforce_signature_policy(p, require_signature, str(plan))
        if task is not None:
            check_reproduced(p, task, str(plan))
    except CostreamError as e:
        _fail(e)
    signed = ", signature ok" if require_signature is not None else ""
    signed += f", reproduced from {task}" if task is not None else ""
    typer.echo(
        f"{plan}: ok (schema {p.schema_version}, platform {p.platform.id}, "
        f"{len(p.stages)} stages inside the runtime envelope, sha256 {p.plan_sha256[:12]}"
        f"{signed})"
    )


@app.command()
def keygen(
    key: Annotated[Path, typer.Argument(help="private key file to create (KEY.pub beside it)")],
) -> None:
    """Create an Ed25519 key pair for signing plans.

    For `compile --sign` and `run --require-signature`.
    """
    from costream_compiler.errors import CostreamError
    from costream_plan.signing import generate_keypair

    try:
        priv, pub = generate_keypair(key)
    except CostreamError as e:
        _fail(e)
    typer.echo(f"wrote {priv} (private, keep it secret) and {pub} (public)")


@app.command()
def schema(
    name: Annotated[SchemaName, typer.Argument(help="which schema")] = SchemaName.task,
    out_dir: Annotated[
        Path | None,
        typer.Option(
            "--out-dir",
            help="write NAME.schema.json files",
        ),
    ] = None,
) -> None:
    """Print (or write) the JSON Schemas of the spec files."""
    from costream_compiler.json_schemas import SCHEMAS, schema_text

    name = SchemaName(name).value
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
    from costream_plan.safe_io import (
        SafeIOError,
        check_output_entries,
        ensure_output_folder,
        write_in_folder,
    )

    try:  # the safe writer: no link followed, no read-only folder, atomic files
        files = [f"{n}.schema.json" for n in names]
        check_output_entries(out_dir, files, what="schema folder (--out-dir)")
        ensure_output_folder(out_dir, what="schema folder (--out-dir)")
        for n, f in zip(names, files, strict=True):
            typer.echo(f"wrote {write_in_folder(out_dir, f, schema_text(n), what='schema file')}")
    except SafeIOError as e:
        _fail(e)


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
    seed: Annotated[
        int, typer.Option(min=0, max=2**32 - 1, help="seed for noise and perturbations")
    ] = 0,
    out: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option("--out", help="run folder (default: runs/NAME/ for the plan NAME.plan.json)"),
    ] = None,
    viewer: Annotated[bool, typer.Option("--viewer", help="open the MuJoCo viewer")] = False,
    perturb: Annotated[
        str | None,
        typer.Option(
            metavar="rotate:DEGdeg@STAGE+Ts",
            help="turn the held part in the grasp by DEG degrees, T seconds into stage STAGE "
            "(sim), e.g. rotate:10deg@insert+0.5s",
        ),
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
    require_signature: Annotated[Optional[Path], _REQUIRE_SIGNATURE] = None,  # noqa: UP045
    video: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(
            metavar="[PATH]",
            help="record an MP4 (overview + close-up, stages and guard events drawn on it); "
            "without PATH: video.mp4 in the --out folder",
        ),
    ] = None,
    video_fps: Annotated[float, typer.Option(help="video frames per simulated second")] = 25.0,
    robot: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(
            "--robot", help="run on the Franka at this address (pip install costream[franka])"
        ),
    ] = None,
    inner_loop: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(help="--robot: 'position' or 'torque' (default: the platform's)"),
    ] = None,
    realtime: Annotated[
        str,
        typer.Option(help="--robot: libfranka's real-time check, 'enforce' or 'ignore'"),
    ] = "enforce",
    tactile: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(
            "--tactile",
            metavar="SOURCE",
            help="--robot: a GelSight Mini (device index or /dev/videoN) or a recording of "
            "one, tracked in its own process for the tactile residual",
        ),
    ] = None,
    tactile_calibration: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option(
            "--tactile-calibration",
            metavar="FILE",
            help="--robot --tactile: the GelSight calibration (photometric model, pad mount)",
        ),
    ] = None,
) -> None:
    """Execute a verified plan (in simulation with --sim, on a Franka with --robot)."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.plan import load_verified_plan

    if video is not None:
        from costream_runtime.video import prefer_headless_gl

        prefer_headless_gl()  # before mujoco loads
    if sim and robot is not None:
        typer.echo("error: --sim and --robot exclude each other; pass one", err=True)
        raise typer.Exit(2)
    if not sim and robot is None:
        typer.echo("error: pass --sim (MuJoCo) or --robot HOST (a Franka arm)", err=True)
        raise typer.Exit(2)
    if robot is not None and video is not None:
        typer.echo("error: --video records simulated runs only (--sim)", err=True)
        raise typer.Exit(2)
    if robot is None and (tactile is not None or tactile_calibration is not None):
        opt = "--tactile" if tactile is not None else "--tactile-calibration"
        typer.echo(
            f"error: {opt} is for --robot runs (in simulation the tactile frames are "
            "rendered from the simulated contact)",
            err=True,
        )
        raise typer.Exit(2)
    try:
        p = load_verified_plan(plan, public_key=require_signature)
        from costream_compiler.plan_policy import enforce_signature_policy

        enforce_signature_policy(p, require_signature, str(plan))
    except CostreamError as e:
        _fail(e)
    if out is None:  # runs/NAME/, so that `costream report runs/NAME` finds it
        from costream_compiler.cli_templates import default_run_dir

        out = default_run_dir(plan)
    if robot is not None:
        from costream_runtime.franka.cli import run_on_robot

        raise typer.Exit(
            run_on_robot(
                p,
                robot,
                inner_loop,
                realtime,
                out,
                not quiet,
                tick,
                typer.echo,
                tactile=tactile,
                tactile_calibration=tactile_calibration,
            )
        )
    from costream_compiler.evaluation.profile import judge_tolerances
    from costream_runtime.run import RunOptions, check_perturbation, run_plan_sim
    from costream_runtime.video import video_path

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
            judge=judge_tolerances(p),
            video=None if video is None else video_path(video, out),
            video_fps=video_fps,
        )
        from costream_runtime.run_checks import check_run_arguments

        check_run_arguments(p, opts)  # before the simulation starts, not after
        check_perturbation(p, opts)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    from costream_compiler.internal_error import note

    note(run_folder=out)
    summary = run_plan_sim(p, opts, echo=typer.echo)
    raise typer.Exit(0 if summary["task_success"] else 1)


@app.command(name="eval")
def eval_tasks(
    paths: Annotated[
        Optional[list[Path]],  # noqa: UP045
        typer.Argument(help="task files or folders of examples (or --family)"),
    ] = None,
    trials: Annotated[
        int, typer.Option(min=1, max=MAX_TRIALS, help="randomised trials per task and condition")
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
        Optional[int],  # noqa: UP045
        typer.Option(
            min=1,
            max=MAX_JOBS,
            help="trials run at once: local worker processes (seeded alike), default 1; with "
            "--ray auto the local Ray instance's CPUs (default all), with --ray HOST:PORT a "
            "cap on trials in flight",
            show_default=False,
        ),
    ] = None,
    out: Annotated[
        Path, typer.Option("--out", help="output folder: trials.jsonl, table.md, table.json")
    ] = Path("evals/latest"),
    resume: Annotated[
        bool, typer.Option("--resume", help="skip trials already in OUT/trials.jsonl")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the table as JSON")] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", help="no progress display and no line per trial")
    ] = False,
    ray: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(
            "--ray",
            metavar="auto|HOST:PORT",
            help="run the trials as Ray tasks: 'auto' starts a local Ray instance, HOST:PORT "
            "joins a running cluster's head (pip install costream[ray])",
        ),
    ] = None,
    as_html: Annotated[
        bool,
        typer.Option(
            "--html",
            help="also OUT/report.html, each trial linked to its run folder (OUT/runs/...)",
        ),
    ] = False,
    family: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option(
            help="a family description (families/*.yaml): draw --tasks variants with --seed "
            "into OUT/tasks, run them, and tabulate by class (OUT/family_table.md)",
        ),
    ] = None,
    tasks: Annotated[
        Optional[int],  # noqa: UP045
        typer.Option(min=1, help="--family: variants to draw (default 24)", show_default=False),
    ] = None,
    seed: Annotated[
        Optional[int],  # noqa: UP045
        typer.Option(
            min=0,
            help="--family: the generator seed (default 0). Published tables use seeds from "
            "10000 up, never used while debugging; debug on 0-999",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Randomised trials, tabulated with 95 % intervals (the paper's Table 1).

    Per trial: draw a true world, perceive it, compile from that, run on the truth, judge it.
    With --family: a drawn set of a task family, also tabulated by class (docs/families.md).
    """
    from costream_compiler.evaluation.cli_support import prepare_eval, run_eval

    if family is not None:
        from costream_compiler.families.cli import eval_family

        opts = dict(trials=trials, conditions=conditions, perturb=perturb, ablate=ablate,
                    jobs=jobs, out=out, resume=resume, json=as_json, quiet=quiet, ray=ray,
                    html=as_html)  # fmt: skip
        return eval_family(family, paths, tasks, seed, opts)
    if tasks is not None or seed is not None or not paths:
        what = "--tasks and --seed draw a --family" if paths else "give task paths or --family"
        typer.echo(f"error: {what}", err=True)
        raise typer.Exit(2)
    try:
        target = None
        if ray is not None:
            from costream_compiler.evaluation.ray_backend import check_ray_option

            target = check_ray_option(ray)
        spec = prepare_eval(paths, trials, conditions, perturb, ablate)
        spec.run_folders = as_html
        from costream_plan.safe_io import SafeIOError, check_output_entries

        try:  # before the work: a file, a device or a link as --out, or links inside it
            check_output_entries(out, EVAL_FILES, what="evaluation folder (--out)")
        except SafeIOError as e:
            raise ValueError(f"--out: {e}") from None
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    from costream_compiler.evaluation.ray_backend import RayUnavailableError

    try:
        table = run_eval(
            spec,
            out,
            jobs,
            resume,
            as_json,
            echo=typer.echo,
            ray=target,
            progress=False if quiet else None,
        )
    except RayUnavailableError as e:  # raised before any trial runs
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    if as_html:
        from costream_compiler.evaluation.html_report import write_eval_html

        page = write_eval_html(out, table)
        typer.echo(f"wrote {page}", err=as_json)
    if as_json:
        typer.echo(json.dumps(table, indent=2))


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="run folder written by costream run")],
    as_html: Annotated[
        bool,
        typer.Option("--html", help="one self-contained page instead: RUN_DIR/report.html"),
    ] = False,
) -> None:
    """Plot force and pose error against time with stage boundaries and guard events."""
    from costream_runtime.report import RunFolderError, make_report
    from costream_runtime.report_html import make_html_report

    try:
        files = [make_html_report(run_dir)] if as_html else make_report(run_dir)
    except RunFolderError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    for f in files:
        typer.echo(f"wrote {f}")


from costream_runtime.franka.cli import register_robot_check  # noqa: E402

register_robot_check(app)  # costream robot-check HOST (runtime/franka/check.py)
from costream_compiler import cli_spec_tools, cli_templates  # noqa: E402,F401  (lint, templates)
from costream_compiler.draft import cli as _draft_cli  # noqa: E402,F401  (registers draft)
from costream_compiler.families import cli as _families_cli  # noqa: E402,F401  (family)

use_clean_help(app)  # after every command is registered (cli_style.py)


def main() -> None:
    """The ``costream`` entry point: exit 0 ok, 1 task failed, 2 invalid input, 3 internal
    error (one line instead of a traceback; ``COSTREAM_DEBUG=1`` shows the traceback)."""
    from costream_compiler.cli_args import optional_values

    sys.argv[1:] = optional_values(sys.argv[1:])  # a bare --video: into the run folder
    try:
        app()
    except KeyboardInterrupt:  # pragma: no cover
        sys.exit(130)
    except Exception as e:  # the last line of defence: a bug, never a raw traceback
        from costream_compiler.internal_error import report

        command = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
        sys.exit(report(e, command))


if __name__ == "__main__":  # pragma: no cover
    main()
