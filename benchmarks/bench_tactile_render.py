"""Render time of one simulated GelSight Mini frame of the drill bit (one core).

The drill bit of the drill-insertion scene (8 mm, 70 mm long, the helical flutes with the
run-out its ``scene.yaml`` declares as its ``surface``) lies across the 320x240 pad as
the simulated grasp holds it: axis along the pad's y (down the image rows), the pad
18.8 mm up the bit from its centre (so it sees the flutes and, near one edge, the
run-out), pressed into the gel by the 60 N grasp force (the indentation, ~0.8 mm, is
solved from the gel model). Over the sequence the bit turns 12 deg about the pad normal
(the in-hand rotation of the reactive trials), creeps 1 mm along its axis and 0.3 mm
sideways, and rocks 10 um on the pad. Each frame is rendered as
:class:`costream_runtime.reactive.SimTactileSource` renders it (normal noise 0.01, seeded
generator): that is the RESULT line. Also printed: the same frames without noise, and the
noise draws alone: the renderer's table sampler and, side by side, numpy's
``standard_normal`` (the sampler it replaced).
One warm-up pass, then every frame of ``--passes`` passes is timed.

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

from costream_plan.se3 import SE3
from costream_runtime.tactile.gelsight_sim import (
    GELSIGHT_MINI,
    CylinderShape,
    render,
    standard_normal_f32,
)
from costream_runtime.tactile.surface import texture_from_surface

BIT = {  # examples/drill_insertion/scene.yaml
    "geometry": {"type": "cylinder", "radius": 0.004, "height": 0.07},
    "surface": {
        "relief": "flutes",
        "amplitude_mm": 0.25,
        "period_mm": 45,
        "starts": 2,
        "runout_z_mm": 10.5,
    },
}
GRIP_FORCE_N = 60.0  # the platform calibration's grasp force


def slip_sequence(n_frames: int, rate_hz: float = 25.0):
    """Poses ``T_sensor_obj`` of the bit slipping in the grasp, at ``rate_hz``."""
    r = BIT["geometry"]["radius"]
    # Axis along -y (sensor), resting on the gel (36 um in, as the physics engine has it).
    T0 = SE3.from_rpy_deg([0.0, 0.0188, r - 3.6e-5], [90.0, 0.0, 0.0])
    for k in range(n_frames):
        s = k / max(n_frames - 1, 1)
        rock = 1e-5 * np.sin(2 * np.pi * 0.4 * k / rate_hz)
        D = SE3.from_rpy_deg([0.3e-3 * np.sin(np.pi * s), -1e-3 * s, rock], [0.0, 0.0, 12.0 * s])
        yield D @ T0


def time_renders(shape, poses, passes: int, noise_std: float) -> np.ndarray:
    """Per-frame render times (ms) over ``passes`` passes, after one warm-up pass."""
    rng = np.random.default_rng(7919)
    times = []
    for p in range(passes + 1):
        for T in poses:
            t0 = time.perf_counter()
            render(shape, T, grip_force_n=GRIP_FORCE_N, noise_std=noise_std, rng=rng)
            if p > 0:
                times.append(time.perf_counter() - t0)
    return np.array(times) * 1e3


def time_noise_draws(n_frames: int, sampler: str) -> np.ndarray:
    """Per-frame time (ms) of a frame's 307 200 Gaussian draws alone (normals and depth):
    ``"table"`` is the renderer's sampler (:func:`standard_normal_f32`), ``"numpy"`` numpy's
    ``standard_normal`` (float32, ziggurat), side by side."""
    rng = np.random.default_rng(7919)
    n = GELSIGHT_MINI.height_px * GELSIGHT_MINI.width_px * 4
    times = []
    for _ in range(n_frames):
        t0 = time.perf_counter()
        if sampler == "table":
            standard_normal_f32(rng, n)
        else:
            rng.standard_normal(n, dtype=np.float32)
        times.append(time.perf_counter() - t0)
    return np.array(times) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=250)
    ap.add_argument("--passes", type=int, default=2)
    args = ap.parse_args()

    g = BIT["geometry"]
    bit = CylinderShape(g["radius"], g["height"], texture_from_surface(BIT["surface"]))
    poses = list(slip_sequence(args.frames))
    contact = [int(render(bit, T, grip_force_n=GRIP_FORCE_N).mask.sum()) for T in poses]
    print(
        f"{bit}\n{args.frames} poses, {args.passes} timed passes, 320x240; contact pixels "
        f"{min(contact)}-{max(contact)}"
    )
    t_clean = time_renders(bit, poses, args.passes, 0.0)
    t_ms = time_renders(bit, poses, args.passes, 0.01)
    t_table = time_noise_draws(args.frames * args.passes, "table")
    t_numpy = time_noise_draws(args.frames * args.passes, "numpy")
    for name, t in (
        ("without noise", t_clean),
        ("noise 0.01 (SimTactileSource)", t_ms),
        ("(its Gaussian draws alone)", t_table),
        ("(numpy's standard_normal, same)", t_numpy),
    ):
        print(
            f"{name:>30}: median {np.median(t):.3f} ms, "
            f"p90 {np.percentile(t, 90):.3f} ms, min {t.min():.3f} ms"
        )
    print(
        f"RESULT render_ms_median={np.median(t_ms):.3f} "
        f"render_ms_p90={np.percentile(t_ms, 90):.3f} frames={t_ms.size} "
        f"noise_ms_median={np.median(t_table):.3f} "
        f"numpy_noise_ms_median={np.median(t_numpy):.3f}"
    )


if __name__ == "__main__":
    main()
