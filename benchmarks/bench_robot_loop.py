"""The 1 kHz loop of ``costream run --robot`` against franka-sim, for both inner loops.

Runs the drill plan (compiled for the FR3) with the ``position`` and the ``torque`` inner
loop through the real pylibfranka client against franka-sim (the libfranka network
protocol, with its communication-constraint and motion-limit reflexes enforced) in a
private network namespace, and reports per loop: the measured period between consecutive
robot states (median, p99, p99.9, max), the runtime's own work per cycle (state in ->
command out), the robot's command success rate (mean and lowest of its 100-command
windows) and whether every stage ran.

Figures, not a gate: franka-sim is a Python/MuJoCo process on a shared, non-real-time
machine, and its pose-interface checks run an inverse kinematics per command (it then
serves the position loop at roughly a third of real time), so the period here is mostly
the simulator's; a real FR3 sends a state every 1 ms.

    python benchmarks/bench_robot_loop.py [--stages N]   # needs root (ip netns), make franka-sim
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def _plan(tmp: Path, stages: int | None) -> Path:
    from costream_compiler.compiler import compile_task
    from costream_compiler.plan import write_plan

    d = tmp / "task"
    shutil.copytree(REPO / "examples" / "drill_insertion", d)
    text = (d / "task.yaml").read_text()
    text = re.sub(r"(?m)^platform: franka_panda$", "platform: franka_fr3", text)
    if stages is not None:
        starts = [m.start() for m in re.finditer(r"(?m)^  - name: ", text)]
        if stages < len(starts):
            text = text[: starts[stages]]
    (d / "task.yaml").write_text(text)
    out = d / "plan.json"
    write_plan(compile_task(d / "task.yaml"), out)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stages", type=int, default=None, help="only the plan's first N stages")
    args = ap.parse_args()
    from costream_runtime.franka.simserver import SimServer, can_run

    why = can_run()
    fsim = REPO / ".cache" / "franka-sim"
    if why is None and not (fsim / ".installed").exists():
        subprocess.run(["make", "-s", "franka-sim"], cwd=REPO, check=True)
    if why:
        print(f"skipped: {why}")
        print("RESULT skipped=1")
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="bench_robot_"))
    plan = _plan(tmp, args.stages)
    res: dict[str, dict] = {}
    with SimServer(fsim) as sim:
        for loop in ("position", "torque"):
            out = tmp / loop
            t0 = time.perf_counter()
            r = subprocess.run(
                [*sim.prefix(), sys.executable, "-m", "costream_compiler.cli", "run", str(plan),
                 "--robot", "127.0.0.1", "--realtime", "ignore", "--inner-loop", loop,
                 "--out", str(out), "--quiet"],
                capture_output=True, text=True, cwd=REPO, timeout=900,
            )  # fmt: skip
            wall = time.perf_counter() - t0
            if not (out / "summary.json").exists():
                print(r.stdout, r.stderr, file=sys.stderr)
                raise SystemExit(f"the {loop} run wrote no summary (exit {r.returncode})")
            s = json.loads((out / "summary.json").read_text())
            tm = s["timing"]
            sw = [e for e in s.get("stage_impedance", []) if e.get("switched")]
            res[loop] = tm | {
                "switches": len(sw),
                "switch_ms": max((e["robot_time_ms"] for e in sw), default=0.0),
                "ok": int(s["completed"]),
                "stages": f"{s['stages_done']}/{s['stages_total']}",
                "errors": s["robot_errors"],
                "wall": wall,
            }
            print(
                f"{loop:8s} loop: {s['stages_done']}/{s['stages_total']} stages, "
                f"{tm['ticks']} ticks; period median {tm['period_median_ms']:.3f} ms, "
                f"p99 {tm['period_p99_ms']:.3f} ms, p99.9 {tm['period_p999_ms']:.3f} ms, "
                f"max {tm['period_max_ms']:.3f} ms; work per cycle (state in -> command "
                f"out) median {tm['work_median_ms']:.3f} ms, p99 {tm['work_p99_ms']:.3f} ms, "
                f"p99.9 {tm['work_p999_ms']:.3f} ms; command success rate mean "
                f"{tm['command_success_rate_mean']:.4f}, min {tm['command_success_rate_min']:.3f}; "
                f"lost-command ticks {tm['lost_cycle_ticks']}; overruns {tm['overruns']} "
                f"(longest {tm['missed_cycles_max_run']} missed cycles); impedance switches "
                f"{len(sw)} (longest {res[loop]['switch_ms']:.0f} ms of robot time); robot "
                f"errors {s['robot_errors'] or 'none'} ({wall:.0f} s wall)"
            )
    shutil.rmtree(tmp, ignore_errors=True)
    fields = []
    for loop, tm in res.items():
        k = "pos" if loop == "position" else "tq"
        fields += [
            f"{k}_period_ms_median={tm['period_median_ms']:.3f}",
            f"{k}_period_ms_p99={tm['period_p99_ms']:.3f}",
            f"{k}_period_ms_p999={tm['period_p999_ms']:.3f}",
            f"{k}_work_ms_median={tm['work_median_ms']:.3f}",
            f"{k}_work_ms_p99={tm['work_p99_ms']:.3f}",
            f"{k}_success_rate_mean={tm['command_success_rate_mean']:.4f}",
            f"{k}_success_rate_min={tm['command_success_rate_min']:.3f}",
            f"{k}_stages_ok={tm['ok']}",
            f"{k}_robot_errors={len(tm['errors'])}",
            f"{k}_missed_max_run={tm['missed_cycles_max_run']}",
            f"{k}_impedance_switches={tm['switches']}",
        ]
    print("RESULT " + " ".join(fields))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
