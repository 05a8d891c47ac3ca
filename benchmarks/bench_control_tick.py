"""Control-tick time and real-time factor of the drill insertion (issue: runtime).

Runs the compiled drill plan in MuJoCo ``--runs`` times and records, for every 1 ms tick,
the time from "state read" to "command ready": robot model update (Pinocchio), wrench
estimate, reactive behavior, composer, admittance, impedance, torque safety and guards —
everything but the physics step and the log write. Ticks on which a 25 Hz tactile frame
arrives also render the simulated GelSight image (sim-only work) and run NormalFlow; they are
reported separately. Targets: median <= 50 us, p99.9 <= 300 us; real-time factor >= 10x.

    python benchmarks/bench_control_tick.py [--runs 5]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    from costream_compiler.compiler import compile_task
    from costream_runtime.executor import Executor
    from costream_runtime.reactive import SimTactileSource, TactileResidual, shape_for
    from costream_runtime.recorder import Recorder
    from costream_runtime.robot_model import RobotModel
    from costream_runtime.sim.mujoco_backend import MujocoBackend

    plan = compile_task(REPO / "examples" / "drill_insertion" / "task.yaml")
    ticks, tactile, rtfs = [], [], []
    for seed in range(args.runs):
        backend = MujocoBackend(plan["scene"], seed=seed)
        bit = next(o for o in plan["scene"]["objects"] if o["id"] == "drill_bit")
        reactive = TactileResidual(SimTactileSource(backend, "drill_bit", shape_for(bit), seed))
        ex = Executor(plan, backend, RobotModel.load(), Recorder(), reactive=reactive)
        ex.tick_ns = []
        t0 = time.perf_counter()
        res = ex.run()
        wall = time.perf_counter() - t0
        sim_s = backend.read().t_s
        rtfs.append(sim_s / wall)
        ticks.extend(ex.tick_ns)
        tactile.extend(ex.tick_tactile)
        print(
            f"run {seed}: completed={res.completed} {len(ex.tick_ns)} ticks, {sim_s:.2f} s "
            f"simulated in {wall:.2f} s (real-time factor {sim_s / wall:.2f}x)",
            flush=True,
        )
    us = np.asarray(ticks) / 1000.0
    tac = np.asarray(tactile, dtype=bool)
    ctl = us[~tac]
    med, p999 = float(np.median(ctl)), float(np.percentile(ctl, 99.9))
    med_all, p999_all = float(np.median(us)), float(np.percentile(us, 99.9))
    tac_med = float(np.median(us[tac])) if tac.any() else float("nan")
    print(
        f"control tick over {len(ctl)} ticks without a tactile frame: median {med:.1f} us, "
        f"p99 {np.percentile(ctl, 99):.1f} us, p99.9 {p999:.1f} us (targets 50 / 300 us)"
    )
    print(
        f"all {len(us)} ticks: median {med_all:.1f} us, p99.9 {p999_all:.1f} us; "
        f"{int(tac.sum())} tactile ticks (render + NormalFlow) median {tac_med / 1000:.2f} ms"
    )
    rtf = statistics.median(rtfs)
    print(f"real-time factor of the whole drill run: median {rtf:.2f}x (target >= 10x)")
    print(
        f"RESULT tick_us_median={med:.1f} tick_us_p999={p999:.1f} "
        f"tick_all_us_p999={p999_all:.1f} tactile_tick_ms_median={tac_med / 1000:.2f} "
        f"ticks={len(us)} realtime_factor={rtf:.2f}"
    )


if __name__ == "__main__":
    main()
