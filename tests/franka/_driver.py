"""Run a plan on the robot at 127.0.0.1 (franka-sim in the tests' network namespace) and
record what was streamed; prints the run's summary as one JSON line at the end.

    python tests/franka/_driver.py PLAN --loop position|torque --out DIR
        [--stall-at T --stall-ms MS]   stall the client once, T s into the run (robot time)
        [--interrupt-at T]             raise KeyboardInterrupt T s into the run (Ctrl-C)
        [--tactile SOURCE --tactile-calibration FILE]   the GelSight process beside the loop
        [--signal-at T --signal SIGTERM]   send a signal to itself T s into the run
        [--control FILE --inject T:JSON]   a franka-sim shim request (push, reflex) at T
        [--set KEY=JSON]               override a setting of the envelope's franka: block
        [--away-rad X --signal-after S]  start X rad off the plan's start; signal S s later

The streamed commands (after the backend's limits: the pose or the torques actually sent,
with the robot time of the state they answer), and the robot's own record of the previous
command in each state (``O_T_EE_c`` / ``tau_J_d``), stop included, go to DIR/stream.npz.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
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
    ap.add_argument("--signal-at", type=float, default=None, help="send SIGNAL to itself at T")
    ap.add_argument("--signal", default="SIGTERM")
    ap.add_argument(
        "--signal-group",
        action="store_true",
        help="send it to the whole process group (as a terminal's Ctrl-C): the hand's too",
    )
    ap.add_argument("--set", action="append", default=[], help="KEY=JSON: a franka setting")
    ap.add_argument("--away-rad", type=float, default=0.0, help="first move joint 1 off start")
    ap.add_argument(
        "--signal-after", type=float, default=None, help="send --signal S s after that move"
    )
    ap.add_argument("--control", type=Path, default=None, help="franka-sim shim's request file")
    ap.add_argument(
        "--inject", action="append", default=[], help="T:JSON, a shim request at robot time T"
    )
    a = ap.parse_args()

    from costream_compiler.plan import load_verified_plan
    from costream_runtime.franka.run import RobotOptions, run_plan_robot

    plan = load_verified_plan(a.plan)
    if a.signal_group:
        os.setpgrp()  # a group of its own (with the hand's process), as a shell job has
    trace: list = []
    state = {"stalled": False, "signalled": False}
    injects = sorted((float(t), js) for t, js in (x.split(":", 1) for x in a.inject))

    def hook(backend):  # wrap apply: record what reached the robot, inject faults
        apply = backend.apply
        backend.trace = trace
        if a.away_rad:  # off the plan's start, so that the run moves there first
            q = np.asarray(plan.scene.robot.q, dtype=float)
            q[0] += a.away_rad
            backend.move_to(q, echo=lambda _m: None)
        if a.signal_after is not None:
            import threading

            pid, sig = os.getpid(), getattr(signal, a.signal)
            threading.Timer(a.signal_after, lambda: os.kill(pid, sig)).start()

        def recording_apply(cmd):
            t = backend._t
            if a.stall_at is not None and not state["stalled"] and t >= a.stall_at:
                state["stalled"] = True
                time.sleep(a.stall_ms / 1000.0)
            if a.interrupt_at is not None and t >= a.interrupt_at:
                raise KeyboardInterrupt
            while injects and t >= injects[0][0]:
                with open(a.control, "a") as f:
                    f.write(injects.pop(0)[1] + "\n")
            if a.signal_at is not None and not state["signalled"] and t >= a.signal_at:
                state["signalled"] = True
                sig = getattr(signal, a.signal)
                if a.signal_group:
                    os.killpg(0, sig)
                else:
                    os.kill(os.getpid(), sig)
            apply(cmd)

        backend.apply = recording_apply

    opts = RobotOptions(
        host="127.0.0.1",
        inner_loop=a.loop,
        realtime="ignore",
        out_dir=a.out,
        tactile=a.tactile,
        tactile_calibration=a.tactile_calibration,
        settings_override={k: json.loads(v) for k, v in (kv.split("=", 1) for kv in a.set)},
    )
    summary = run_plan_robot(plan, opts, echo=print, backend_hook=hook)
    a.out.mkdir(parents=True, exist_ok=True)
    np.savez(
        a.out / "stream.npz",
        t_s=np.asarray([x[0] for x in trace]),
        robot=np.asarray([x[1] for x in trace]),
        cmd=np.asarray([x[2] for x in trace]),
        motion=np.asarray([x[3] for x in trace]),
    )
    print(json.dumps(summary, default=str))
    return 0 if summary["task_success"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
