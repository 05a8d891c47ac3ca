"""NormalFlow tracking rate and accuracy on a simulated in-hand slip sequence (one core).

A drill bit (8 mm, helical flutes with run-out to the shank) is held across a GelSight Mini
pad and slips for 10 s at 25 Hz: axial creep 1.5 mm, lateral drift 0.3 mm, 4° about the
pad normal, 1° tilt, and the grip indentation breathing between 0.7 and 0.9 mm. Frames
(normal noise 0.01) are rendered up front; only ``estimate`` is timed, warm-started from
the previous estimate as the runtime does. The baseline is the same estimator cold-started
from the identity on every frame, measured in the same run.

Run: ``.venv/bin/python benchmarks/bench_normalflow.py [--frames 250]``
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
    CylinderShape,
    HelicalFlutes,
    contact_motion,
    render,
)
from costream_runtime.tactile.normalflow import NormalFlowTracker

RADIUS_M = 0.004


def slip_sequence(n_frames: int, rate_hz: float = 25.0):
    """Yield ``(T_sensor_obj, indentation_m)`` of a smooth slip."""
    T0 = SE3.from_translation([0.0, 0.0, RADIUS_M]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])
    for k in range(n_frames):
        s = k / max(n_frames - 1, 1)
        t_s = k / rate_hz
        D = SE3.from_rpy_deg([1.5e-3 * s, 0.3e-3 * np.sin(np.pi * s), 0.0], [0.0, 1.0 * s, 4.0 * s])
        yield D @ T0, 0.8e-3 + 0.1e-3 * np.sin(2 * np.pi * 0.2 * t_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=250)
    args = ap.parse_args()

    bit = CylinderShape(RADIUS_M, 0.06, HelicalFlutes(runout_z_m=0.0))
    rng = np.random.default_rng(0)
    poses = list(slip_sequence(args.frames))
    frames = [render(bit, T, indentation_m=d, noise_std=0.01, rng=rng) for T, d in poses]
    (T_ref, d_ref) = poses[0]
    truth = [contact_motion(T_ref, T, d_ref, d) for T, d in poses]

    tracker = NormalFlowTracker()
    tracker.set_reference(frames[0].normal, frames[0].depth, frames[0].mask)

    def run(warm: bool):
        times, et, er, iters, n_bad = [], [], [], [], 0
        est = None
        for f, gt in zip(frames, truth, strict=True):
            t0 = time.perf_counter()
            res = tracker.estimate(f.normal, f.depth, f.mask, init=est if warm else None)
            times.append(time.perf_counter() - t0)
            n_bad += not res.ok
            est = res.T_ref_cur if res.ok else est
            dt_m, dr_rad = res.T_ref_cur.distance(gt)
            et.append(dt_m * 1e3)
            er.append(np.degrees(dr_rad))
            iters.append(res.iterations)
        return np.array(times), np.array(et), np.array(er), np.array(iters), n_bad

    run(True)  # warm-up (caches, allocator)
    t_w, et_w, er_w, it_w, bad_w = run(True)
    t_c, et_c, er_c, it_c, bad_c = run(False)
    fps_w = 1.0 / np.median(t_w)
    fps_c = 1.0 / np.median(t_c)
    print(f"frames: {len(frames)} (320x240, 3000 samples, one thread)")
    for name, t, et, er, it, bad in (
        ("warm-start", t_w, et_w, er_w, it_w, bad_w),
        ("cold-start (baseline)", t_c, et_c, er_c, it_c, bad_c),
    ):
        print(
            f"{name:>22}: median {np.median(t) * 1e3:.2f} ms ({1 / np.median(t):.0f} Hz), "
            f"p95 {np.percentile(t, 95) * 1e3:.2f} ms, iterations median {np.median(it):.0f}, "
            f"not ok {bad}; translation error median {np.median(et):.4f} / max "
            f"{et.max():.4f} mm; rotation error median {np.median(er):.4f} / max "
            f"{er.max():.4f} deg"
        )
    print(f"warm/cold speed ratio: {fps_w / fps_c:.2f}")
    print(
        f"RESULT fps_median={fps_w:.1f} trans_err_mm_median={np.median(et_w):.4f} "
        f"rot_err_deg_median={np.median(er_w):.4f} trans_err_mm_max={et_w.max():.4f} "
        f"rot_err_deg_max={er_w.max():.4f} fps_cold_median={fps_c:.1f}"
    )


if __name__ == "__main__":
    main()
