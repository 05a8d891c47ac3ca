"""Throughput of ``costream eval``: trials per minute with --jobs 1 vs --jobs 2.

Runs the same randomised sweep (default: ``examples/press_button``, the shortest task, full
condition, 4 trials) with one worker and with two, ``--repeats`` times each, alternating, in
the same invocation (jobs 1 is the baseline), with ``OMP_NUM_THREADS=1`` for both (the
workers get it anyway; DESIGN.md section 7). Also checks that both give the same table.
Medians; ``--sweep`` adds one timed sweep of every example x ``--sweep-trials`` x full.
``--ray auto`` (or ``HOST:PORT``; needs ``costream[ray]``) adds the same sweep as Ray tasks
(``--ray auto``: a local instance with 2 CPUs, like ``--jobs 2``), ``--repeats`` times in one
Ray session, whose start-up is timed apart, and checks it gives the same table too.

    OMP_NUM_THREADS=1 python benchmarks/bench_eval.py [--trials 4] [--repeats 3]
                                                      [--sweep --sweep-trials 15] [--ray auto]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

from costream_compiler.evaluation.cli_support import prepare_eval
from costream_compiler.evaluation.runner import run_trials, tabulate

REPO = Path(__file__).resolve().parent.parent


def sweep(tasks: list[Path], trials: int, jobs: int, ray: Any = None) -> tuple[float, dict]:
    spec = prepare_eval(tasks, trials, "full", None, None)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        recs = run_trials(spec, Path(tmp), jobs=jobs, ray=ray)
        wall = time.perf_counter() - t0
    return wall, tabulate(recs, spec.conditions)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", type=Path, default=REPO / "examples" / "press_button" / "task.yaml")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sweep", action="store_true", help="also time examples x N x full")
    ap.add_argument("--sweep-trials", type=int, default=15)
    ap.add_argument("--ray", metavar="auto|HOST:PORT", help="also time the sweep on Ray")
    args = ap.parse_args()
    rate: dict[int, list[float]] = {1: [], 2: []}
    tables: dict[int, dict] = {}
    for _ in range(args.repeats):
        for jobs in (1, 2):
            wall, tables[jobs] = sweep([args.task], args.trials, jobs)
            rate[jobs].append(60.0 * args.trials / wall)
            print(f"jobs {jobs}: {args.trials} trials in {wall:.1f} s")
    same = tables[1] == tables[2]
    r1, r2 = statistics.median(rate[1]), statistics.median(rate[2])
    print(f"median trials/min: jobs 1 {r1:.2f}, jobs 2 {r2:.2f}; same table: {same}")
    extra = ""
    if args.ray:
        from costream_compiler.evaluation.ray_backend import check_ray_option, ray_session

        t0 = time.perf_counter()
        with ray_session(check_ray_option(args.ray), jobs=2) as session:
            start = time.perf_counter() - t0
            ray_rate = []
            for _ in range(args.repeats):
                wall, ray_table = sweep([args.task], args.trials, 2, ray=session)
                ray_rate.append(60.0 * args.trials / wall)
                print(f"ray {args.ray}: {args.trials} trials in {wall:.1f} s")
        rr = statistics.median(ray_rate)
        same_ray = ray_table == tables[1]
        print(
            f"{session.describe()}: started in {start:.1f} s; median trials/min {rr:.2f} "
            f"(jobs 1 {r1:.2f}, jobs 2 {r2:.2f}); same table as jobs 1: {same_ray}"
        )
        extra += (
            f" trials_per_min_ray={rr:.2f} ray_start_s={start:.1f} same_table_ray={int(same_ray)}"
        )
    if args.sweep:
        wall, _ = sweep([REPO / "examples"], args.sweep_trials, 2)
        print(f"examples x {args.sweep_trials} trials x full, jobs 2: {wall:.0f} s")
        extra = f" sweep_wall_s={wall:.0f}"
    print(
        f"RESULT trials_per_min_jobs1={r1:.2f} trials_per_min_jobs2={r2:.2f} "
        f"speedup={r2 / r1:.2f} same_table={int(same)}{extra}"
    )


if __name__ == "__main__":
    main()
