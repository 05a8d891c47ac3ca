"""What ``costream eval`` does around the sweep: check every input before any trial runs,
start or join Ray for ``--ray``, show progress on stderr (:mod:`.progress`: done/total,
rate, ETA, successes so far), write ``table.md`` / ``table.json``."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from costream_compiler.evaluation.profile import load_task_profile, profile_path
from costream_compiler.evaluation.runner import (
    EvalSpec,
    parse_conditions,
    run_trials,
    table_markdown,
    tabulate,
)
from costream_plan.safe_io import write_in_folder

if TYPE_CHECKING:
    from costream_compiler.evaluation.ray_backend import RaySession, RayTarget


def find_tasks(paths: list[Path]) -> list[Path]:
    """Task files named directly, or ``*/task.yaml`` / ``task.yaml`` inside folders."""
    tasks: list[Path] = []
    for p in paths:
        if p.is_dir():
            tasks += sorted(p.glob("*/task.yaml")) + sorted(p.glob("task.yaml"))
        elif p.is_file():
            tasks.append(p)
        else:
            raise ValueError(f"{p}: no such file or folder")
    if not tasks:
        raise ValueError("no task.yaml found in the given paths")
    return tasks


def prepare_eval(
    paths: list[Path],
    trials: int,
    conditions: str,
    perturb: str | None,
    ablate: str | None,
) -> EvalSpec:
    """Validate everything a sweep needs; raises ValueError (exit 2) before any trial runs."""
    from costream_compiler.errors import CostreamError, InputError
    from costream_compiler.evaluation.trial import _nominal
    from costream_runtime.run import Perturbation, turnable_stages

    if trials < 1:
        raise ValueError(f"--trials must be at least 1, got {trials}")
    if ablate not in (None, "reactive"):
        raise ValueError(f"unknown --ablate {ablate!r}; valid choices: reactive")
    conds = parse_conditions("ablate-reactive" if ablate else conditions)
    tasks = [str(t) for t in find_tasks(paths)]
    spec = EvalSpec(tasks, conds, trials)
    for t in tasks:
        try:
            plan = _nominal(t)
        except InputError as e:  # with each error's source line and suggestion
            raise ValueError(e.render_full()) from None
        except CostreamError as e:
            raise ValueError(str(e)) from None
        spec.profiles[t] = load_task_profile(Path(t), plan.platform.id)
    if perturb:
        p = Perturbation.parse(perturb)
        # the stage must exist and hold a rigid part (what `costream run` also refuses)
        holding = {t: turnable_stages(_nominal(t)) for t in tasks}
        having = [t for t in tasks if p.stage in holding[t]]
        if not having:
            names = sorted({n for ns in holding.values() for n in ns})
            raise ValueError(
                f"--perturb: no task has a stage {p.stage!r} that holds a rigid part; valid "
                f"choices: {', '.join(names) or 'none'}"
            )
        spec.perturb = {t: perturb for t in having}
    return spec


def run_eval(
    spec: EvalSpec,
    out: Path,
    jobs: int | None,
    resume: bool,
    quiet: bool,
    echo: Callable[[str], None] = print,
    ray: RayTarget | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Run the sweep with a progress display and write the tables; returns the table.

    ``quiet``: nothing on stdout but what ``echo`` is given at the end by the caller (the
    ``--json`` table); ``progress``: the stderr display (:class:`.progress.EvalProgress`)
    — None: a live status line when stderr is a terminal, else one line per trial unless
    ``quiet``; False: none (``--quiet``); True: a live line even when not a terminal.

    ``jobs``: local worker processes (None: one); with ``ray``, the CPUs of the local
    instance ``auto`` starts (None: all) or the trials in flight on a cluster (None: as many
    as it schedules). Ray is started or joined before anything is written: failing that
    raises :class:`~.ray_backend.RayUnavailableError` (a ValueError, exit 2)."""
    with contextlib.ExitStack() as stack:
        session = None
        if ray is not None:
            from costream_compiler.evaluation.ray_backend import ray_session

            session = stack.enter_context(ray_session(ray, jobs))
            if not quiet:
                echo(session.describe())
        return _run_eval(spec, out, jobs or 1, resume, quiet, echo, session, progress)


def _run_eval(
    spec: EvalSpec,
    out: Path,
    jobs: int,
    resume: bool,
    quiet: bool,
    echo: Callable[[str], None],
    session: RaySession | None,
    progress: bool | None = None,
) -> dict[str, Any]:
    import sys

    from costream_compiler.evaluation.progress import EvalProgress, is_terminal

    platforms = sorted({_platform(t) for t in spec.tasks})
    profiles = [str(profile_path(p)) for p in platforms]
    if not quiet:
        echo(f"evaluation profile: {', '.join(profiles)}")
    work = spec.work()
    done: list[dict[str, Any]] = []
    if resume:
        from costream_compiler.evaluation.runner import read_done

        wanted = {t.key for t in work}
        done = [r for k, r in read_done(out / "trials.jsonl").items() if k in wanted]
    live = is_terminal(sys.stderr) if progress is None else progress
    display = EvalProgress(
        work,
        done,
        live=live,
        log=progress is not False and (live or not quiet),
    )
    with display:
        records = run_trials(spec, out, jobs, resume, display.result, ray=session)
    table = tabulate(records, spec.conditions)
    table["profiles"] = profiles
    table["trials_per_cell"] = spec.trials
    write_in_folder(out, "table.json", json.dumps(table, indent=2, sort_keys=True) + "\n")
    md = table_markdown(table, profiles)
    write_in_folder(out, "table.md", md)
    if not quiet:
        echo("")
        echo(md.rstrip())
        echo(f"wrote {out / 'trials.jsonl'}, {out / 'table.md'}, {out / 'table.json'}")
    return table


def _platform(task: str) -> str:
    from costream_compiler.evaluation.trial import _nominal

    return _nominal(task).platform.id
