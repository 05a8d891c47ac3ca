"""``costream eval``: trials over tasks x conditions x seeds, in local worker processes.

Each trial is :func:`~costream_compiler.evaluation.trial.run_trial` (module level, so a
``spawn`` worker can run it); results are written by the driver only (one JSON line per trial
to ``trials.jsonl``, flushed as each arrives), so an interrupted sweep resumes with
``--resume`` by skipping the (task, condition, seed, perturb) keys already there. The table is
computed from the records sorted by key, so it is the same whatever the order trials finish
in, sequentially, with ``--jobs`` or on Ray (``--ray``, :mod:`.ray_backend`: each trial a Ray
task, its record written here by the driver all the same). Worker processes get
``OMP_NUM_THREADS=1`` (a 2-core Pool of multi-threaded BLAS oversubscribes; DESIGN.md
section 7).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from costream_compiler.evaluation.trial import CONDITIONS, run_trial, task_name, wilson_interval
from costream_plan.safe_io import ensure_output_folder, open_append

if TYPE_CHECKING:
    from costream_compiler.evaluation.ray_backend import RaySession


@dataclass(frozen=True)
class Trial:
    """One unit of work."""

    task: str
    condition: str
    seed: int
    perturb: str | None = None
    #: the trial's run folder (log, events, summary, report.html), None: none written
    run_dir: str | None = None

    @property
    def key(self) -> tuple[str, str, int, str]:
        return (task_name(self.task), self.condition, self.seed, self.perturb or "")


def run_folder_name(key: tuple[str, str, int, str]) -> str:
    """A trial's run folder, relative to the sweep's output folder."""
    task, condition, seed, perturb = key
    tail = "-" + re.sub(r"[^\w.-]+", "_", perturb) if perturb else ""
    return f"runs/{task}/{condition}/seed{seed}{tail}"


def record_key(rec: dict[str, Any]) -> tuple[str, str, int, str]:
    return (rec["task"], rec["condition"], int(rec["seed"]), rec.get("perturb") or "")


@dataclass
class EvalSpec:
    """What a sweep runs (validated before any trial starts)."""

    tasks: list[str]
    conditions: list[str]
    trials: int
    perturb: dict[str, str | None] = field(default_factory=dict)  # per task
    profiles: dict[str, dict[str, Any]] = field(default_factory=dict)  # per task
    #: write each trial's run folder under OUT/runs (``costream eval --html`` links them)
    run_folders: bool = False

    def work(self) -> list[Trial]:
        return [
            Trial(t, c, s, self.perturb.get(t))
            for t in self.tasks
            for c in self.conditions
            for s in range(self.trials)
        ]


def parse_conditions(text: str) -> list[str]:
    """``full,ablate-reactive`` -> names; raises ValueError listing the valid choices."""
    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CONDITIONS]
    if bad or not names:
        raise ValueError(
            f"unknown condition {', '.join(bad) or repr(text)}; valid choices: "
            f"{', '.join(CONDITIONS)}"
        )
    return list(dict.fromkeys(names))


def read_done(path: Path) -> dict[tuple[str, str, int, str], dict[str, Any]]:
    """Records already in ``trials.jsonl`` (a torn last line from a killed run is skipped)."""
    done: dict[tuple[str, str, int, str], dict[str, Any]] = {}
    if not path.is_file():
        return done
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        done[record_key(rec)] = rec
    return done


def _run(t: Trial, profile: dict[str, Any]) -> dict[str, Any]:
    run_dir = Path(t.run_dir) if t.run_dir else None
    return run_trial(t.task, t.condition, t.seed, profile, t.perturb, run_dir=run_dir)


def run_trials(
    spec: EvalSpec,
    out_dir: Path,
    jobs: int = 1,
    resume: bool = False,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    ray: RaySession | None = None,
) -> list[dict[str, Any]]:
    """Run the sweep's missing trials, appending each to ``out_dir/trials.jsonl``: on
    ``ray`` (a connected :class:`~.ray_backend.RaySession`) when given, else ``jobs`` local
    processes (one: in this process)."""
    ensure_output_folder(out_dir, what="evaluation folder (--out)")  # never through a link
    path = out_dir / "trials.jsonl"
    done = read_done(path) if resume else {}
    if not resume and path.exists():
        path.unlink()
    todo = [t for t in spec.work() if t.key not in done]
    if spec.run_folders:
        todo = [dataclasses.replace(t, run_dir=str(out_dir / run_folder_name(t.key))) for t in todo]
    results = dict(done)
    with open_append(path, what="trials log") as f:

        def keep(rec: dict[str, Any]) -> None:
            if spec.run_folders:
                rec = rec | {"run_dir": run_folder_name(record_key(rec))}
            results[record_key(rec)] = rec
            f.write(json.dumps(rec, sort_keys=True) + "\n")
            f.flush()
            if on_result is not None:
                on_result(rec)

        if ray is not None:
            ray.run(_run, todo, spec.profiles, keep)
        elif jobs <= 1:
            for t in todo:
                keep(_run(t, spec.profiles[t.task]))
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            os.environ["OMP_NUM_THREADS"] = "1"  # inherited by the spawned workers
            ctx = multiprocessing.get_context("spawn")  # no forked MuJoCo / EGL state
            with ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
                futs = [pool.submit(_run, t, spec.profiles[t.task]) for t in todo]
                for fut in as_completed(futs):
                    keep(fut.result())
    wanted = {t.key for t in spec.work()}
    return [results[k] for k in sorted(results) if k in wanted]


def tabulate(records: Iterable[dict[str, Any]], conditions: list[str]) -> dict[str, Any]:
    """Table 1: per task x condition, successes / trials with a 95 % Wilson interval."""
    cells: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        cells.setdefault((r["task"], r["condition"]), []).append(r)
    tasks = sorted({t for t, _ in cells})
    rows = []
    for t in tasks:
        row: dict[str, Any] = {"task": t}
        for c in conditions:
            every = cells.get((t, c), [])
            # a trial whose simulation went unstable is no evidence either way: reported
            # beside the cell, not counted in it
            rs = [r for r in every if not r.get("sim_unstable")]
            n, k = len(rs), sum(bool(r["success"]) for r in rs)
            lo, hi = wilson_interval(k, n)
            failures: dict[str, int] = {}
            for r in rs:
                if not r["success"]:
                    key = f"{r['failed_stage']}"
                    failures[key] = failures.get(key, 0) + 1
            row[c] = {
                "successes": k,
                "trials": n,
                "wilson95": [round(lo, 3), round(hi, 3)],
                "failures_by_stage": dict(sorted(failures.items())),
                "perturbation_not_reached": sum(
                    1 for r in rs if r.get("perturbation_reached") is False
                ),
                "sim_unstable": len(every) - len(rs),
            }
        rows.append(row)
        rows += _subtask_rows(t, cells, conditions)
    return {"conditions": conditions, "rows": rows}


def _subtask_rows(
    task: str, cells: dict[tuple[str, str], list[dict[str, Any]]], conditions: list[str]
) -> list[dict[str, Any]]:
    """For a task the judge checks at several stages (an assembly's subtasks): one row per
    judged stage, ``<task> / <stage>``, counting the trials in which that stage's world check
    ran and held (one that never ran, the run having stopped before it, counts as failed)."""
    stages: list[str] = []
    for c in conditions:
        for r in cells.get((task, c), []):
            for chk in (r.get("judge") or {}).get("checks", []):
                if chk.get("stage") and chk["stage"] not in stages:
                    stages.append(chk["stage"])
    if len(stages) < 2:
        return []
    out = []
    for st in stages:
        row: dict[str, Any] = {"task": f"{task} / {st}", "subtask_of": task}
        for c in conditions:
            rs = [r for r in cells.get((task, c), []) if not r.get("sim_unstable")]
            k = sum(
                any(
                    chk.get("stage") == st and chk.get("ok")
                    for chk in (r.get("judge") or {}).get("checks", [])
                )
                for r in rs
            )
            lo, hi = wilson_interval(k, len(rs))
            row[c] = {
                "successes": k,
                "trials": len(rs),
                "wilson95": [round(lo, 3), round(hi, 3)],
                "failures_by_stage": {},
                "perturbation_not_reached": 0,
                "sim_unstable": 0,
            }
        out.append(row)
    return out


def table_markdown(table: dict[str, Any], profile_paths: list[str]) -> str:
    """The table as Markdown, shaped like the paper's Table 1."""
    conds = table["conditions"]
    lines = [
        "| task | " + " | ".join(conds) + " |",
        "|---|" + "---|" * len(conds),
    ]
    for row in table["rows"]:
        cells = []
        for c in conds:
            x = row[c]
            lo, hi = x["wilson95"]
            cell = f"{x['successes']}/{x['trials']} [{lo:.2f}, {hi:.2f}]"
            if x["sim_unstable"]:
                cell += f" ({x['sim_unstable']} unstable, not counted)"
            if x["perturbation_not_reached"]:
                cell += f" ({x['perturbation_not_reached']} perturbation not reached)"
            cells.append(cell)
        lines.append(f"| {row['task']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "successes/trials [95 % Wilson interval]; randomised worlds from "
        + ", ".join(profile_paths),
    ]
    return "\n".join(lines) + "\n"
