"""Render time of one simulated GelSight Mini frame of the drill bit (one core).

The drill bit of the drill-insertion scene (8 mm, 70 mm long, helical flutes with run-out
to the shank) lies across the 320x240 pad, pressed 0.7-0.9 mm into the gel, and slips
slowly: axial creep 1.5 mm, lateral drift 0.3 mm, 4 deg about the pad normal, 1 deg tilt —
the pose sequence of ``bench_normalflow.py``. Each frame is rendered as
:class:`costream_runtime.reactive.SimTactileSource` renders it (normal noise 0.01, seeded
generator); one warm-up pass, then every frame of ``--passes`` passes is timed.

Run: ``.venv/bin/python benchmarks/bench_tactile_render.py [--frames 250] [--passes 2]``
"""

from __future__ import annotations

import os

os.environ["OMP_NUM_THREADS"] = "1"
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["MKL_NUM_THREADS"] = "1"

import argparse
import time

import numpy as np

from costream_compiler.se3 import SE3
from costream_runtime.reactive import INDENTATION_M
from costream_runtime.tactile.gelsight_sim import CylinderShape, HelicalFlutes, render

RADIUS_M = 0.004
LENGTH_M = 0.07


def slip_sequence(n_frames: int, rate_hz: float = 25.0):
    """Yield ``(T_sensor_obj, indentation_m)`` of a smooth slip of the bit on the pad."""
    T0 = SE3.from_translation([0.0, 0.0, RADIUS_M]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])
    for k in range(n_frames):
        s = k / max(n_frames - 1, 1)
        t_s = k / rate_hz
        D = SE3.from_rpy_deg([1.5e-3 * s, 0.3e-3 * np.sin(np.pi * s), 0.0], [0.0, 1.0 * s, 4.0 * s])
        yield D @ T0, INDENTATION_M + 0.1e-3 * np.sin(2 * np.pi * 0.2 * t_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=250)
    ap.add_argument("--passes", type=int, default=2)
    args = ap.parse_args()

    # Flutes end 30% of the half-length above the centre, as reactive.shape_for builds it.
    bit = CylinderShape(RADIUS_M, LENGTH_M, HelicalFlutes(runout_z_m=0.15 * LENGTH_M))
    poses = list(slip_sequence(args.frames))
    rng = np.random.default_rng(7919)
    times = []
    for p in range(args.passes + 1):
        for T, d in poses:
            t0 = time.perf_counter()
            f = render(bit, T, indentation_m=d, noise_std=0.01, rng=rng)
            dt = time.perf_counter() - t0
            if p > 0:
                times.append(dt)
    t_ms = np.array(times) * 1e3
    med, p90 = np.median(t_ms), np.percentile(t_ms, 90)
    print(
        f"frames: {t_ms.size} ({args.passes} passes of {args.frames}), 320x240, "
        f"contact pixels in the last frame: {int(f.mask.sum())}"
    )
    print(f"render: median {med:.3f} ms, p90 {p90:.3f} ms, min {t_ms.min():.3f} ms")
    print(f"RESULT render_ms_median={med:.3f} render_ms_p90={p90:.3f} frames={t_ms.size}")


if __name__ == "__main__":
    main()
