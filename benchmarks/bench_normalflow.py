"""NormalFlow tracking rate and accuracy on a simulated in-hand slip sequence (one core).

A drill bit (8 mm, helical flutes with run-out to the shank) is held across a GelSight Mini
pad and slips for 10 s at 25 Hz: axial creep 1.5 mm, lateral drift 0.3 mm, 4° about the
pad normal, 1° tilt, and the grip indentation breathing between 0.7 and 0.9 mm. Frames
(normal noise 0.01) are rendered up front; only ``estimate`` is timed, warm-started from
the previous estimate as the runtime does. The baseline is the same estimator cold-started
from the identity on every frame, measured in the same run.

Run: ``.venv/bin/python benchmarks/bench_normalflow.py [--frames 250]``

Side by side with the reference NormalFlow (``../shared/refs/normalflow``, MIT) on
identical inputs: ``--side-by-side --ref-python /tmp/nfref/bin/python`` (a separate
virtual environment with numpy, scipy and ``opencv-python-headless<5``; the reference is
run there by ``normalflow_ref_driver.py`` and never imported by the project). Frames of
four parts — the drill bit (declared flutes), a knurled and a grained box face, a smooth
square peg (its edges) — rendered with noise 0.01 under a 60 N grip; both get the same
normals (the reference as gradients), heights and contact mask (depth > 0.1 mm, a real
reconstruction's). Sweep from each part's starting frame: in-plane translations of
0.25-5 mm in 8 directions and turns of 1-10 deg about the pad normal, cold (identity
start) and warm (started at 80 % of the true motion); and each part's reference against
the other parts' frames (unrelated contacts, 3 poses each). Per implementation: median
and p99 time, median translation/rotation error of accepted estimates, accepted but
wrong (> 0.05 mm or 0.5 deg), rejected; RESULT line at the end.
"""

from __future__ import annotations

import os

os.environ["OMP_NUM_THREADS"] = "1"
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["MKL_NUM_THREADS"] = "1"

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.tactile.gelsight_sim import (
    BoxShape,
    CylinderShape,
    HelicalFlutes,
    Knurl,
    contact_motion,
    render,
)
from costream_runtime.tactile.normalflow import NormalFlowTracker
from costream_runtime.tactile.surface import Grain, texture_from_surface

RADIUS_M = 0.004


def slip_sequence(n_frames: int, rate_hz: float = 25.0):
    """Yield ``(T_sensor_obj, indentation_m)`` of a smooth slip."""
    T0 = SE3.from_translation([0.0, 0.0, RADIUS_M]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])
    for k in range(n_frames):
        s = k / max(n_frames - 1, 1)
        t_s = k / rate_hz
        D = SE3.from_rpy_deg([1.5e-3 * s, 0.3e-3 * np.sin(np.pi * s), 0.0], [0.0, 1.0 * s, 4.0 * s])
        yield D @ T0, 0.8e-3 + 0.1e-3 * np.sin(2 * np.pi * 0.2 * t_s)


# ---- side by side with the reference -------------------------------------------------
DRILL_FLUTES = {  # examples/drill_insertion/scene.yaml
    "relief": "flutes", "amplitude_mm": 0.25, "period_mm": 45, "starts": 2, "runout_z_mm": 10.5
}  # fmt: skip
FACE = (0.03, 0.012, 0.02)
PARTS = {
    "drill_bit": (
        CylinderShape(RADIUS_M, 0.07, texture_from_surface(DRILL_FLUTES)),
        SE3.from_rpy_deg([0.0, 0.0188, RADIUS_M], [90.0, 0.0, 0.0]),
    ),
    "knurled_face": (BoxShape(FACE, Knurl()), SE3.from_translation([0.0, 0.002, 0.01])),
    "grained_face": (
        BoxShape(FACE, Grain(1.5e-3, 1e-4, seed=3)),
        SE3.from_translation([0.0, 0.002, 0.01]),
    ),
    "square_peg": (
        BoxShape((0.01, 0.01, 0.07)),
        SE3.from_rpy_deg([0.0, 0.0, 0.005], [90.0, 0.0, 0.0]),
    ),
}
MASK_DEPTH_M = 1e-4
WRONG_MM, WRONG_DEG = 0.05, 0.5


def _motions() -> list[SE3]:
    """In-plane translations (0.25-5 mm, 8 directions) and turns (1-10 deg, both ways)."""
    out = []
    for m_mm in (0.25, 0.5, 1.0, 2.0, 5.0):
        for k in range(8):
            a = k * np.pi / 4
            out.append(SE3.from_translation([m_mm * 1e-3 * np.cos(a), m_mm * 1e-3 * np.sin(a), 0]))
    for deg in (1.0, 2.0, 5.0, 10.0):
        for sign in (1.0, -1.0):
            out.append(SE3.from_rpy_deg([0.0, 0.0, 0.0], [0.0, 0.0, sign * deg]))
    return out


def _partial(T: SE3, frac: float) -> SE3:
    """``exp(frac · log T)``: a start part of the way along the true motion (warm)."""
    return SE3.exp(frac * T.log())


def side_by_side(ref_python: str, ref_path: str | None) -> None:
    rng = np.random.default_rng(0)
    frames, poses, cases = [], [], []  # cases: (ref idx, tar idx, truth, init, kind)

    def add(shape, T):
        f = render(shape, T, grip_force_n=60.0, noise_std=0.01, rng=rng)
        frames.append(f)
        poses.append(T)
        return len(frames) - 1

    starts = {name: add(shape, T) for name, (shape, T) in PARTS.items()}
    for name, (shape, T0) in PARTS.items():
        i = starts[name]
        for D in _motions():
            j = add(shape, D @ T0)
            gt = contact_motion(T0, D @ T0, frames[i].indentation_m, frames[j].indentation_m)
            cases.append((i, j, gt, SE3.identity(), "cold", name))
            cases.append((i, j, gt, _partial(gt, 0.8), "warm", name))
    for name in PARTS:
        for other, (shape, T_other) in PARTS.items():
            if other == name:
                continue
            for D in (SE3.identity(), SE3.from_translation([1e-3, 0, 0]),
                      SE3.from_rpy_deg([0, 0, 0], [0, 0, 5])):  # fmt: skip
                j = add(shape, D @ T_other)
                cases.append((starts[name], j, None, SE3.identity(), "unrelated", name))
    masks = [f.depth > MASK_DEPTH_M for f in frames]
    s_mm = 0.0634
    # ---- ours
    trackers = {}
    for i in starts.values():
        tr = NormalFlowTracker()
        tr.set_reference(frames[i].normal, frames[i].depth, masks[i])
        trackers[i] = tr
    for i, j, _, init, _, _ in cases[:8]:  # warm-up
        trackers[i].estimate(frames[j].normal, frames[j].depth, masks[j], init=init)
    ours = []
    for i, j, _, init, _, _ in cases:
        f = frames[j]
        t0 = time.perf_counter()
        r = trackers[i].estimate(f.normal, f.depth, masks[j], init=init)
        ours.append((time.perf_counter() - t0, r.T_ref_cur if r.ok else None))
    # ---- reference, in its own interpreter, on the same arrays
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        G = np.stack([-f.normal[..., :2] / f.normal[..., 2:3] for f in frames]).astype(np.float32)
        H = np.stack([-f.depth * 1e3 / s_mm for f in frames]).astype(np.float32)
        np.savez(
            src,
            G=G,
            H=H,
            C=np.stack(masks),
            pairs=np.array([(i, j) for i, j, *_ in cases]),
            init=np.stack([c[3].matrix() for c in cases]),
            mm_per_pixel=s_mm,
        )
        env = dict(os.environ, OMP_NUM_THREADS="1")
        if ref_path:
            env["NORMALFLOW_REF"] = ref_path
        driver = Path(__file__).with_name("normalflow_ref_driver.py")
        subprocess.run([ref_python, str(driver), str(src), str(dst)], check=True, env=env)
        out = np.load(dst)
        ref = [
            (float(t), None if np.isnan(T).any() else SE3.from_matrix(T))
            for T, t in zip(out["T"], out["times"], strict=True)
        ]
    # ---- compare
    print(
        f"{len(frames)} frames (320x240, noise 0.01, 60 N), {len(cases)} estimates each; "
        f"parts: {', '.join(PARTS)}"
    )
    result = {}
    for impl, res in (("ours", ours), ("ref", ref)):
        times = np.array([t for t, _ in res]) * 1e3
        row = {"ms_median": np.median(times), "ms_p99": np.percentile(times, 99)}
        for kind in ("cold", "warm"):
            et, er, wrong, rejected = [], [], 0, 0
            for (_, _, gt, _, k, _), (_, T) in zip(cases, res, strict=True):
                if k != kind:
                    continue
                if T is None:
                    rejected += 1
                    continue
                dt_m, dr_rad = T.distance(gt)
                et.append(dt_m * 1e3)
                er.append(np.degrees(dr_rad))
                wrong += et[-1] > WRONG_MM or er[-1] > WRONG_DEG
            row[f"{kind}_trans_err_mm_median"] = np.median(et) if et else float("nan")
            row[f"{kind}_rot_err_deg_median"] = np.median(er) if er else float("nan")
            row[f"{kind}_wrong"] = wrong
            row[f"{kind}_rejected"] = rejected
        row["unrelated_accepted"] = sum(
            T is not None for c, (_, T) in zip(cases, res, strict=True) if c[4] == "unrelated"
        )
        result[impl] = row
        print(f"{impl:>5}: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items()))
    speed = result["ref"]["ms_median"] / result["ours"]["ms_median"]
    print(f"speed-up (median time, reference / ours): {speed:.2f}x")
    fields = [f"speedup={speed:.2f}"]
    for impl in ("ours", "ref"):
        r = result[impl]
        fields += [
            f"{impl}_ms_median={r['ms_median']:.2f}",
            f"{impl}_ms_p99={r['ms_p99']:.2f}",
            f"{impl}_wrong={r['cold_wrong'] + r['warm_wrong']}",
            f"{impl}_rejected={r['cold_rejected'] + r['warm_rejected']}",
            f"{impl}_unrelated_accepted={r['unrelated_accepted']}",
        ]
    print("RESULT " + " ".join(fields))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=250)
    ap.add_argument("--side-by-side", action="store_true", help="compare with the reference")
    ap.add_argument("--ref-python", default="/tmp/nfref/bin/python",
                    help="Python of the venv with the reference's dependencies")  # fmt: skip
    ap.add_argument("--ref-path", default=None, help="the reference's folder (default: "
                    "../shared/refs/normalflow)")  # fmt: skip
    args = ap.parse_args()
    if args.side_by_side:
        side_by_side(args.ref_python, args.ref_path)
        return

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
