"""Seeded trials of the drill insertion under an in-hand perturbation, with and without the
reactive behavior (paper's ablation: 15/15 with it, 3/15 without).

Each trial compiles nothing new: it runs the compiled drill plan in simulation with
``--perturb rotate:10deg@insert+0.5s`` (the bit is turned 10 degrees in the grasp about the
pad normal, half a second into the insertion), once as is and once with
``--ablate reactive`` (no tactile residual, no force loop). Success is judged in the world.

    python benchmarks/trials_reactive_ablation.py [--trials 20] [--perturb rotate:10deg@insert+0.5s]
    python benchmarks/trials_reactive_ablation.py --trials 20 --vary   # per-seed perturbations
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--perturb", default="rotate:10deg@insert+0.5s")
    ap.add_argument("--task", default=str(REPO / "examples" / "drill_insertion" / "task.yaml"))
    ap.add_argument(
        "--vary",
        action="store_true",
        help="draw each seed's perturbation: 6-12 deg at insert+0.3..0.8 s",
    )
    args = ap.parse_args()
    from costream_compiler.compiler import compile_task
    from costream_compiler.plan import write_plan
    from costream_runtime.run import RunOptions, run_plan_sim

    plan = compile_task(Path(args.task))
    with tempfile.TemporaryDirectory() as tmp:
        write_plan(plan, Path(tmp) / "plan.json")
    results: dict[str, list[dict]] = {"reactive": [], "ablated": []}
    import numpy as np

    for seed in range(args.trials):
        perturb = args.perturb
        if args.vary:  # deterministic per seed
            rng = np.random.default_rng(1000 + seed)
            perturb = f"rotate:{rng.uniform(6.0, 12.0):.1f}deg@insert+{rng.uniform(0.3, 0.8):.2f}s"
        for name, ablate in (("reactive", None), ("ablated", "reactive")):
            t0 = time.perf_counter()
            s = run_plan_sim(
                plan,
                RunOptions(seed=seed, perturb=perturb, ablate=ablate, verbose=False),
                echo=lambda _m: None,
            )
            ins = next((c for c in s["world"]["checks"] if c.get("stage") == "insert"), {})
            results[name].append(s)
            print(
                f"seed {seed:2d} {name:8s} {perturb} success={int(s['task_success'])} "
                f"depth={ins.get('depth_m', float('nan')) * 1000:6.2f} mm "
                f"lateral={ins.get('lateral_m', float('nan')) * 1000:6.2f} mm "
                f"angle={ins.get('axis_angle_deg', float('nan')):5.2f} deg "
                f"perturbation={s['perturbation_applied_deg']:5.2f} deg "
                f"retries={sum(st['retries'] for st in s['stages'])} "
                f"wall={time.perf_counter() - t0:5.1f} s",
                flush=True,
            )
    n = args.trials
    ok_r = sum(s["task_success"] for s in results["reactive"])
    ok_a = sum(s["task_success"] for s in results["ablated"])
    pert = statistics.median(s["perturbation_applied_deg"] for s in results["reactive"])
    print(f"with reactive behavior:    {ok_r}/{n} insertions succeeded")
    print(f"reactive behavior ablated: {ok_a}/{n} insertions succeeded")
    print(
        f"RESULT trials={n} reactive_success={ok_r} ablated_success={ok_a} "
        f"reactive_rate={ok_r / n:.2f} ablated_rate={ok_a / n:.2f} "
        f"perturbation_deg_median={pert:.2f}"
    )


if __name__ == "__main__":
    main()
