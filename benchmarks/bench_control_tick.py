"""Control-tick time and real-time factor of the drill insertion (issue: runtime).

Runs the compiled drill plan in MuJoCo and records, for every 1 ms tick, the time from
"state read" to "command ready": robot model update (Pinocchio), wrench estimate, composer,
admittance, impedance, torque safety, guards and supervisor — everything but the physics
step. Ticks on which a 25 Hz tactile frame arrives also render the simulated GelSight image
(sim-only work) and run NormalFlow; they are reported separately.

The compiled tick (``runtime/_tick.c``) runs ``--runs`` times (>= 10^5 ticks by default);
the Python reference tick runs ``--baseline-runs`` times in the same process, as the
baseline. ``--async-runs`` more compiled runs use the asynchronous tactile estimator
(render + NormalFlow in a worker process, as ``costream run`` does), ``--thread-runs`` the
same on a worker thread; their real-time factors are printed beside the inline one. The
variants run interleaved, seed by seed (a shared machine's load falls on all of them).
Targets: median <= 50 us, p99.9 <= 300 us; real-time factor >= 10x (inline), >= 15x
(asynchronous).

    python benchmarks/bench_control_tick.py [--runs 6] [--baseline-runs 2] [--async-runs 2]
        [--thread-runs 0] [--ceiling-runs 0]

``--ceiling-runs`` adds runs with no tactile estimator: the loop alone, the most any
asynchronous estimator could reach on this machine.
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


def _one_run(plan, kind: str, seed: int, estimator: str = "inline") -> dict:
    """One drill run: its control-tick times (ns), tactile-tick flags, real-time factor."""
    from costream_runtime.async_estimator import AsyncTactileResidual
    from costream_runtime.executor import Executor
    from costream_runtime.reactive import SimTactileSource, TactileResidual, tactile_shape
    from costream_runtime.recorder import Recorder
    from costream_runtime.robot_model import RobotModel
    from costream_runtime.sim.mujoco_backend import MujocoBackend

    scene = plan.scene.model_dump(mode="json")
    backend = MujocoBackend(scene, seed=seed)
    bit = next(o for o in scene["objects"] if o["id"] == "drill_bit")
    shape = tactile_shape(backend, bit)
    reactive = TactileResidual(SimTactileSource(backend, "drill_bit", shape, seed))
    if estimator == "none":  # the loop's ceiling: no tactile frames at all
        reactive = None
    elif estimator in ("process", "thread"):  # `costream run` uses the process, 60 ms latency
        reactive = AsyncTactileResidual(reactive, worker=estimator)
    ex = Executor(plan, backend, RobotModel.load(), Recorder(), reactive=reactive, tick=kind)
    ex.tick_ns = []
    t0 = time.perf_counter()
    res = ex.run()
    wall = time.perf_counter() - t0
    frames = ""
    if isinstance(reactive, AsyncTactileResidual):
        reactive.close()
        c = np.asarray(reactive.compute_s) * 1e3
        frames = (
            f"; worker frames median {np.median(c):.2f} ms, {reactive.late} of {c.size} "
            f"waited for ({reactive.wait_s * 1e3:.0f} ms)"
        )
    sim_s = backend.read().t_s
    print(
        f"{kind} tick, {estimator} estimator, seed {seed}: completed={res.completed} "
        f"{len(ex.tick_ns)} ticks, {sim_s:.2f} s simulated in {wall:.2f} s "
        f"(real-time factor {sim_s / wall:.2f}x){frames}",
        flush=True,
    )
    return {"ticks": ex.tick_ns, "tactile": ex.tick_tactile, "rtf": sim_s / wall}


def _summary(runs: list[dict]) -> dict | None:
    if not runs:
        return None
    us = np.concatenate([np.asarray(r["ticks"], dtype=float) for r in runs]) / 1000.0
    tac = np.concatenate([np.asarray(r["tactile"], dtype=bool) for r in runs])
    ctl = us[~tac]
    return {
        "n": len(ctl),
        "median": float(np.median(ctl)),
        "p99": float(np.percentile(ctl, 99)),
        "p999": float(np.percentile(ctl, 99.9)),
        "tactile_ms": float(np.median(us[tac])) / 1000 if tac.any() else float("nan"),
        "n_tactile": int(tac.sum()),
        "rtf": statistics.median(r["rtf"] for r in runs),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=6, help="compiled-tick runs (19 k ticks each)")
    ap.add_argument("--baseline-runs", type=int, default=2, help="Python reference runs")
    ap.add_argument(
        "--async-runs", type=int, default=2,
        help="compiled-tick runs with the asynchronous tactile estimator (the others: inline)",
    )  # fmt: skip
    ap.add_argument(
        "--thread-runs", type=int, default=0,
        help="compiled-tick runs with the asynchronous estimator on a thread, not a process",
    )  # fmt: skip
    ap.add_argument(
        "--ceiling-runs", type=int, default=0,
        help="compiled-tick runs with no tactile estimator at all: the real-time factor the "
        "loop alone reaches, the most an asynchronous estimator could give",
    )  # fmt: skip
    args = ap.parse_args()
    from costream_compiler.compiler import compile_task
    from costream_runtime.tick import compiled_available

    if not compiled_available():
        sys.exit("the compiled tick is not built: reinstall (pip install -e .) with a C compiler")
    plan = compile_task(REPO / "examples" / "drill_insertion" / "task.yaml")
    # Interleaved seed by seed, so that a shared machine's load falls on every variant.
    counts = {
        ("compiled", "inline"): args.runs,
        ("compiled", "process"): args.async_runs,
        ("compiled", "thread"): args.thread_runs,
        ("compiled", "none"): args.ceiling_runs,
        ("python", "inline"): args.baseline_runs,
    }
    runs: dict[tuple[str, str], list[dict]] = {k: [] for k in counts}
    for seed in range(max(counts.values())):
        for (kind, estimator), n in counts.items():
            if seed < n:
                runs[kind, estimator].append(_one_run(plan, kind, seed, estimator))
    fast = _summary(runs["compiled", "inline"])
    base = _summary(runs["python", "inline"])
    asyn = _summary(runs["compiled", "process"])
    thrd = _summary(runs["compiled", "thread"])
    ceil = _summary(runs["compiled", "none"])
    for name, r in (("compiled", fast), ("python", base)):
        if r is None:
            continue
        print(
            f"{name} tick over {r['n']} ticks without a tactile frame: "
            f"median {r['median']:.1f} us, "
            f"p99 {r['p99']:.1f} us, p99.9 {r['p999']:.1f} us (targets 50 / 300 us); "
            f"{r['n_tactile']} tactile ticks (render + NormalFlow) "
            f"median {r['tactile_ms']:.2f} ms; "
            f"real-time factor of the whole drill run: median {r['rtf']:.2f}x (target >= 10x)"
        )
    extra = ""
    if base is not None:
        speedup = base["median"] / fast["median"]
        print(f"compiled vs Python reference tick (same run): {speedup:.1f}x faster (median)")
        extra = (
            f" python_tick_us_median={base['median']:.1f} python_tick_us_p999={base['p999']:.1f}"
            f" python_realtime_factor={base['rtf']:.2f} tick_speedup={speedup:.1f}"
        )
    if asyn is not None:
        print(
            f"asynchronous tactile estimator (compiled tick, same seeds): real-time factor "
            f"median {asyn['rtf']:.2f}x vs {fast['rtf']:.2f}x inline (target >= 15x)"
        )
        extra += f" async_realtime_factor={asyn['rtf']:.2f}"
    if thrd is not None:
        print(
            f"the same estimator on a worker thread instead of a process: real-time factor "
            f"median {thrd['rtf']:.2f}x"
        )
        extra += f" thread_realtime_factor={thrd['rtf']:.2f}"
    if ceil is not None:
        print(
            f"no tactile estimator (the loop alone, same seeds): real-time factor median "
            f"{ceil['rtf']:.2f}x; the tactile frames cost the inline run "
            f"{1.0 - fast['rtf'] / ceil['rtf']:.0%} of its speed"
        )
        extra += f" no_tactile_realtime_factor={ceil['rtf']:.2f}"
        if asyn is not None:  # how close the worker comes to the loop's own speed
            print(
                f"the asynchronous estimator runs at {asyn['rtf'] / ceil['rtf']:.0%} of the "
                f"loop's own speed (inline: {fast['rtf'] / ceil['rtf']:.0%})"
            )
            extra += f" async_vs_no_tactile={asyn['rtf'] / ceil['rtf']:.3f}"
    print(
        f"RESULT tick_us_median={fast['median']:.1f} tick_us_p999={fast['p999']:.1f} "
        f"ticks={fast['n']} tactile_tick_ms_median={fast['tactile_ms']:.2f} "
        f"realtime_factor={fast['rtf']:.2f}" + extra
    )


if __name__ == "__main__":
    main()
