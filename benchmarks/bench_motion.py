"""Predictive-behaviour figures: per-tick sampling cost and compile-time cost of templates.

Prints medians; the per-tick cost of :class:`SampledTrajectory` (what the runtime calls
every 1 ms) is compared with evaluating the continuous :class:`Motion` (baseline,
allocates SE3 objects) in the same run. Run:

    .venv/bin/python benchmarks/bench_motion.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from costream_compiler.motion.templates import build
from costream_compiler.motion.timing import DEFAULT_LIMITS
from costream_plan.se3 import SE3

START = SE3.from_rpy_deg([0.0, 0.0, 0.0], [180.0, 0.0, 0.0])
FAR = SE3.from_rpy_deg([0.3, 0.1, -0.05], [180.0, 0.0, 90.0])
CASES = {
    "transfer": ({"clearance_height_m": 0.05}, FAR),
    "insertion_spiral": ({"depth_m": 0.02, "search": "spiral"}, None),
    "coverage": ({"region_size_m": [0.2, 0.1], "lane_spacing_m": 0.02}, None),
}


def _median_us(fn, ts: np.ndarray, repeats: int = 5) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for t in ts:
            fn(float(t))
        runs.append((time.perf_counter() - t0) / len(ts) * 1e6)
    return statistics.median(runs)


def main() -> None:
    compile_ms = {}
    for name, (params, goal) in CASES.items():
        template = "insertion" if name.startswith("insertion") else name
        runs = []
        for _ in range(5):
            t0 = time.perf_counter()
            m = build(template, params, START, goal, DEFAULT_LIMITS)
            _ = m.to_json()
            runs.append((time.perf_counter() - t0) * 1e3)
        compile_ms[name] = statistics.median(runs)
        print(
            f"{name:18s} duration {m.duration_s:6.2f} s, {len(m.times_s):4d} samples, "
            f"build+sample+json median {compile_ms[name]:6.1f} ms"
        )
    m = build("transfer", CASES["transfer"][0], START, FAR, DEFAULT_LIMITS)
    traj = m.sampled()
    ts = np.arange(0.0, m.duration_s, 1e-3)
    tick_us = _median_us(traj.sample, ts)
    base_us = _median_us(m.sample, ts[::10])
    print(
        f"per-tick sample: SampledTrajectory {tick_us:.2f} us, continuous Motion.sample "
        f"(baseline) {base_us:.2f} us, speed-up {base_us / tick_us:.1f}x"
    )
    print(
        "RESULT "
        f"tick_sample_us={tick_us:.2f} baseline_motion_sample_us={base_us:.2f} "
        f"speedup={base_us / tick_us:.1f} "
        + " ".join(f"compile_{k}_ms={v:.1f}" for k, v in compile_ms.items())
    )


if __name__ == "__main__":
    main()
