"""Grounding benchmark: CoStream's casadi solver vs the paper's basinhopping + SLSQP recipe.

Both methods solve the same random problems (random true anchor pose, 3-8 keypoint
pairs, with/without an axis term -- sign-aware or sign-free -- and with/without 0.5 mm
keypoint noise) with the same cost ``Σ w_j J_j`` (from
:mod:`costream_plan.grounding.residuals`, 1 = 1 cm or 1 rad).

* baseline cold: ``scipy.optimize.basinhopping`` (niter 20, SLSQP local minimiser,
  ftol 1e-12, finite-difference gradients as in ReKep) on ``[t, rotation vector]``, from the
  target centroid with identity rotation; baseline warm: one SLSQP from the warm start.
* ours: ``costream_plan.grounding.solve`` cold (closed form / multi-start + LM) and warm.

Warm starts are the truth perturbed by ~2 mm / ~2 deg (a re-observation). A solve succeeds
when the pose is within 1e-5 m / 1e-5 rad of the truth (noise-free) or 2.5 mm / 0.05 rad
(noisy, 5 sigma). casadi functions are built once per problem structure before timing
(their build time is printed separately).

Run: ``python benchmarks/bench_grounding.py [--instances 100] [--niter 20]``.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import basinhopping, minimize  # noqa: E402

from costream_plan.grounding import (  # noqa: E402
    LENGTH_SCALE_M,
    AxisAlign,
    GroundingError,
    PointAlign,
    solve,
)
from costream_plan.grounding.solver import evaluator  # noqa: E402
from costream_plan.se3 import SE3, so3_exp, so3_log  # noqa: E402

NOISE_M = 5e-4


@dataclass
class Instance:
    T_true: SE3
    terms: list
    noisy: bool
    T_warm: SE3
    reducible: bool


def make_instances(n: int, seed: int) -> list[Instance]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        T_true = SE3.from_pos_quat(rng.uniform(-0.5, 0.5, 3), rng.normal(size=4))
        k = 3 + i % 6
        noisy = (i // 6) % 2 == 1
        axis_mode = (i // 12) % 3  # 0 none, 1 sign-aware, 2 sign-free
        P_I = rng.uniform(-0.05, 0.05, (k, 3))
        P_W = T_true @ P_I + (NOISE_M * rng.normal(size=(k, 3)) if noisy else 0.0)
        terms: list = [PointAlign(p, q) for p, q in zip(P_I, P_W, strict=True)]
        if axis_mode:
            a = rng.normal(size=3)
            a /= np.linalg.norm(a)
            b = T_true.rotation @ a
            if noisy:
                b = so3_exp(rng.normal(scale=0.01, size=3)) @ b
            terms.append(AxisAlign(a, b, weight=2.0, sign_aware=axis_mode == 1))
        dw = rng.normal(size=3)
        dv = rng.normal(size=3)
        xi = np.concatenate(
            [0.002 * dv / np.linalg.norm(dv), np.deg2rad(2) * dw / np.linalg.norm(dw)]
        )
        out.append(Instance(T_true, terms, noisy, T_true @ SE3.exp(xi), axis_mode != 2))
    return out


def baseline_cost(inst: Instance):  # type: ignore[no-untyped-def]
    """Vectorised numpy cost on x = [t (3), rotation vector (3)] (same maths as the terms)."""
    pts = [t for t in inst.terms if isinstance(t, PointAlign)]
    axes = [t for t in inst.terms if isinstance(t, AxisAlign)]
    P_I = np.array([t.p_I for t in pts])
    P_W = np.array([t.p_W for t in pts])
    w = np.array([t.weight for t in pts])

    def cost(x: np.ndarray) -> float:
        R = so3_exp(x[3:])
        e = (P_I @ R.T + x[:3] - P_W) / LENGTH_SCALE_M
        c = float(w @ np.einsum("ij,ij->i", e, e))
        for a in axes:
            ra = R @ np.asarray(a.a_I)
            b = np.asarray(a.a_W)
            r = ra - b if a.sign_aware else np.cross(b, ra)
            c += a.weight * float(r @ r)
        return c

    return cost


def to_x(T: SE3) -> np.ndarray:
    return np.concatenate([T.translation, so3_log(T.rotation)])


def to_T(x: np.ndarray) -> SE3:
    return SE3(so3_exp(x[3:]), x[:3])


def success(inst: Instance, T: SE3) -> bool:
    d_m, d_rad = T.distance(inst.T_true)
    return (d_m < 2.5e-3 and d_rad < 0.05) if inst.noisy else (d_m < 1e-5 and d_rad < 1e-5)


SLSQP = {"method": "SLSQP", "options": {"ftol": 1e-12, "maxiter": 200}}


def run_baseline(inst: Instance, niter: int, seed: int) -> tuple[float, SE3, float, float, SE3]:
    cost = baseline_cost(inst)
    x0 = np.concatenate(
        [np.mean([t.p_W for t in inst.terms if isinstance(t, PointAlign)], 0), np.zeros(3)]
    )
    t0 = time.perf_counter()
    bh = basinhopping(cost, x0, niter=niter, minimizer_kwargs=SLSQP, seed=seed)
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    warm = minimize(cost, to_x(inst.T_warm), **SLSQP)
    t_warm = time.perf_counter() - t0
    return t_cold, to_T(bh.x), float(bh.fun), t_warm, to_T(warm.x)


def run_ours(
    inst: Instance, closed_form_start: bool = True
) -> tuple[float, SE3, float, float, SE3, bool]:
    tol = 1.0 if inst.noisy else 1e-8
    ok = True
    t0 = time.perf_counter()
    try:
        res = solve(inst.terms, tolerance=tol, closed_form_start=closed_form_start)
    except GroundingError as e:
        assert e.result is not None
        res, ok = e.result, False
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        warm = solve(inst.terms, warm_start=inst.T_warm, tolerance=tol)
    except GroundingError as e:
        assert e.result is not None
        warm, ok = e.result, False
    t_warm = time.perf_counter() - t0
    return t_cold, res.T_W_I, res.cost, t_warm, warm.T_W_I, ok and warm.method == "warm"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instances", type=int, default=100)
    ap.add_argument("--niter", type=int, default=20, help="basinhopping iterations")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    insts = make_instances(args.instances, args.seed)

    builds = []
    for inst in insts:  # one-off casadi builds, outside the timed solves
        t0 = time.perf_counter()
        f = evaluator(inst.terms)
        if time.perf_counter() - t0 > 1e-4:
            builds.append(time.perf_counter() - t0)
        del f

    ours, ablation, base = [], [], []
    for i, inst in enumerate(insts):
        ours.append(run_ours(inst))
        ablation.append(run_ours(inst, closed_form_start=False))
        base.append(run_baseline(inst, args.niter, args.seed + i))

    def med_ms(xs: list[float]) -> float:
        return 1e3 * float(np.median(xs))

    o_cold = [r[0] for r in ours]
    o_warm = [r[3] for r in ours]
    b_cold = [r[0] for r in base]
    b_warm = [r[3] for r in base]
    o_succ = np.mean(
        [success(s, r[1]) and success(s, r[4]) for s, r in zip(insts, ours, strict=True)]
    )
    b_succ = np.mean(
        [success(s, r[1]) and success(s, r[4]) for s, r in zip(insts, base, strict=True)]
    )
    a_cold = [r[0] for r in ablation]
    a_succ = np.mean(
        [success(s, r[1]) and success(s, r[4]) for s, r in zip(insts, ablation, strict=True)]
    )
    o_cost = np.array([r[2] for r in ours])
    b_cost = np.array([r[2] for r in base])
    not_worse = np.mean(o_cost <= b_cost + 1e-9 * (1.0 + b_cost))
    nonred = [i for i, s in enumerate(insts) if not s.reducible]
    accepted = np.mean([r[5] for r in ours])

    print(
        f"instances: {len(insts)} ({sum(s.noisy for s in insts)} noisy, "
        f"{len(nonred)} with a sign-free axis -> multi-start path); basinhopping niter={args.niter}"
    )
    print(f"casadi build: {len(builds)} structures, median {med_ms(builds):.1f} ms each (cached)")
    print(f"{'':28s}{'ours':>12s}{'basinhop+SLSQP':>18s}")
    print(f"{'median cold time [ms]':28s}{med_ms(o_cold):12.3f}{med_ms(b_cold):18.1f}")
    if nonred:
        print(
            f"{'  .. multi-start subset':28s}{med_ms([o_cold[i] for i in nonred]):12.3f}"
            f"{med_ms([b_cold[i] for i in nonred]):18.1f}"
        )
    print(f"{'median warm time [ms]':28s}{med_ms(o_warm):12.3f}{med_ms(b_warm):18.2f}")
    print(f"{'median final cost (cold)':28s}{np.median(o_cost):12.3g}{np.median(b_cost):18.3g}")
    print(f"{'success rate (cold & warm)':28s}{o_succ:12.3f}{b_succ:18.3f}")
    print(
        f"ours: cost <= baseline cost on {not_worse:.3f} of instances; accepted without "
        f"GroundingError (warm stayed warm) on {accepted:.3f}"
    )
    print(
        f"ablation, ours without the closed-form start (sampled multi-start"
        f" + LM only): median cold {med_ms(a_cold):.3f} ms, success {a_succ:.3f}, "
        f"speed-up {np.median(b_cold) / np.median(a_cold):.1f}x"
    )
    speedup = float(np.median(b_cold) / np.median(o_cold))
    print(f"cold speed-up (median ratio): {speedup:.1f}x")
    print(
        f"RESULT cold_ms_median={med_ms(o_cold):.3f} warm_ms_median={med_ms(o_warm):.3f} "
        f"baseline_cold_ms_median={med_ms(b_cold):.1f} speedup={speedup:.1f} "
        f"success_rate={o_succ:.3f} baseline_success_rate={b_succ:.3f}"
    )


if __name__ == "__main__":
    main()
