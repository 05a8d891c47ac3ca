"""Run a plan on the robot at 127.0.0.1 (franka-sim in the tests' network namespace) and
record what was streamed; prints the run's summary as one JSON line at the end.

    python tests/franka/_driver.py PLAN --loop position|torque --out DIR
        [--stall-at T --stall-ms MS]   stall the client once, T s into the run (robot time)
        [--interrupt-at T]             raise KeyboardInterrupt T s into the run (Ctrl-C)
        [--tactile SOURCE --tactile-calibration FILE]   the GelSight process beside the loop

The streamed commands (after the backend's limits: the pose or the torques actually sent,
with the robot time of the state they answer) go to DIR/stream.npz.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("plan", type=Path)
    ap.add_argument("--loop", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--stall-at", type=float, default=None)
    ap.add_argument("--stall-ms", type=float, default=0.0)
    ap.add_argument("--interrupt-at", type=float, default=None)
    ap.add_argument("--tactile", default=None)
    ap.add_argument("--tactile-calibration", type=Path, default=None)
    a = ap.parse_args()

    from costream_compiler.plan import load_verified_plan
    from costream_runtime.franka.run import RobotOptions, run_plan_robot

    plan = load_verified_plan(a.plan)
    t_s: list[float] = []
    sent: list[np.ndarray] = []
    state = {"stalled": False}

    def hook(backend):  # wrap apply: record what reached the robot, inject faults
        apply = backend.apply

        def recording_apply(cmd):
            t = backend._t
            if a.stall_at is not None and not state["stalled"] and t >= a.stall_at:
                state["stalled"] = True
                time.sleep(a.stall_ms / 1000.0)
            if a.interrupt_at is not None and t >= a.interrupt_at:
                raise KeyboardInterrupt
            n = backend.commands
            apply(cmd)
            if backend.commands > n:  # a command went out
                t_s.append(t)
                if backend.inner_loop == "position":
                    sent.append(backend._pose_limiter.T.copy())
                else:
                    sent.append(backend._tau_limiter.last.copy())

        backend.apply = recording_apply

    opts = RobotOptions(
        host="127.0.0.1",
        inner_loop=a.loop,
        realtime="ignore",
        out_dir=a.out,
        tactile=a.tactile,
        tactile_calibration=a.tactile_calibration,
    )
    summary = run_plan_robot(plan, opts, echo=print, backend_hook=hook)
    a.out.mkdir(parents=True, exist_ok=True)
    np.savez(a.out / "stream.npz", t_s=np.asarray(t_s), cmd=np.asarray(sent))
    print(json.dumps(summary, default=str))
    return 0 if summary["task_success"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
