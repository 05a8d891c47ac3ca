"""NormalFlow (Huang et al. 2025): in-hand pose tracking on GelSight normal maps.

Frame convention. Everything is in the sensor frame ``s`` of
:mod:`costream_runtime.tactile.gelsight_sim` (origin at the centre of the undeformed gel,
``x`` along columns, ``y`` along rows, ``z`` out of the gel). The estimate ``T_ref_cur`` is
the rigid motion, in the sensor frame, that carries the contact geometry of the reference
frame onto that of the current frame: a material point of the object at ``p_ref`` (sensor
coordinates, metres) in the reference frame is at ``p_cur = T_ref_cur @ p_ref`` now.
So if the object slides +1 mm along sensor ``x``, ``T_ref_cur.translation == [1e-3, 0, 0]``
and its rotation is the identity; if it turns by θ about the pad normal through the pad
centre, ``T_ref_cur`` is ``Rz(θ)`` with zero translation. Equivalently, with ``T_s_obj``
the object's true pose, ``T_s_obj_cur = T_ref_cur @ T_s_obj_ref`` (the in-hand slip).

Method (inverse compositional Gauss-Newton, Baker & Matthews 2004). Reference pixels ``u``
(sampled in the eroded reference contact region, preferring high normal gradient /
Laplacian) carry the gel surface point ``q(u) = (x_u, y_u, -D_ref(u))`` and normal
``n(u)``. The warp of ``u`` by ``T = (R, t)`` is the orthographic projection
``W(u; T) = (R q(u) + t)_xy``, and the residual is

    r(u) = R^T N_obs(W(u; T)) - n(u)

over the shared contact pixels (``u`` whose warp lands in the current eroded mask, bilinear
sampling). Linearising the reference moved by a small ``ξ = (ω, v_x, v_y)`` gives the
constant Jacobian

    J(u) ξ = ω × n(u) - ∂n/∂x(u) δ_x(u) - ∂n/∂y(u) δ_y(u),   δ = (ω × q(u) + v)_xy,

precomputed in :meth:`NormalFlowTracker.set_reference`. Each iteration solves the damped
normal equations ``(JᵀJ + λI) ξ = Jᵀ r`` over the shared rows and composes
``T ← T exp(ξ)`` (``t_z`` held at 0: the normal map does not see it); it stops when
``|ω| < 1e-4 rad`` and ``|v| < 1e-3 mm``, or after ``max_iters`` (then the iterate of
lowest cost is kept: on sharp textures GN can cycle at the interpolation-error floor).
The depth translation is then the mean depth discrepancy over the shared patch,

    t_z = mean_u [ -D_obs(W(u; T)) - (R q(u))_z ].

Tracking is lost when fewer than ``max(min_shared_pixels, min_shared_fraction * N)``
samples (``N`` = reference samples) remain shared, e.g. when the object slid off the pad
or contact was lost.

Quality check (the reference NormalFlow rejects a fit whose shared curvature ratio is
below 0.3 or whose curvature cosine similarity is below 0.85). A converged fit is
rejected when

* the shared curvature ratio ``Σ_shared |κ(u)| / Σ |κ(u)|`` (``κ`` the reference's
  normal Laplacian at the samples, precomputed) is below ``min_shared_curvature`` (0.3,
  the reference's threshold): the fit moved most of the relief off the contact; or
* the fit does not explain the target: its mean squared normal residual exceeds both
  ``max_noise_ratio`` times the residual a correct fit leaves (``6 σ²``: the normal noise
  of reference and target, ``σ`` estimated from the reference frame's flat gel, or its
  high-pass part when the contact fills the image) and ``max_unexplained`` (0.15, i.e.
  85 % explained, as the reference's similarity threshold) of the variance of the
  reference normals over the shared samples.

Calibrated on rendered frames (normal noise 0.01; fluted bit, smooth rod, knurled,
grained and plain box faces; ``tests/runtime/test_normalflow_quality.py``): correct fits
leave 0.1-0.4 times the noise residual, converged wrong ones (unrelated contacts,
motions beyond the basin) 10-50 times. Fits that appearance cannot tell apart (a shift
by a knurl's period, the screw motion of a helix) pass, as they do in the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from costream_plan.se3 import SE3, so3_exp

__all__ = ["NormalFlowTracker", "TrackResult"]

_CONV_ROT_RAD = 1e-4  # 0.006°, far below the 0.2° target
_CONV_TRANS_MM = 1e-3  # 1 µm
_MAX_STEP_ROT_RAD = 0.1
_MAX_STEP_TRANS_MM = 1.0
# Least number of contact pixels whose normal leans beyond the noise (see set_reference)
# for the contact to be trackable: 0 on a flat face covering the gel, thousands with an
# edge, a rod or any declared relief in view (rendered frames, noise 0.01).
_MIN_RELIEF_PX = 100
# Least eigenvalue of the mean JᵀJ (motions in mm) of an observable direction: ~3e-4 along
# a straight edge or a smooth rod's axis (the noise floor), >= 3e-3 for any direction a
# relief or an edge pins (rendered frames, noise 0.01).
_MIN_OBSERVABLE_EIG = 2e-3


@dataclass(frozen=True)
class TrackResult:
    """Outcome of one :meth:`NormalFlowTracker.estimate` call.

    Attributes:
        T_ref_cur: motion of the contact geometry from the reference to the current frame
            in the sensor frame (``p_cur = T_ref_cur @ p_ref``; metres). When tracking is
            lost it is the starting guess (``init`` or the identity).
        ok: converged with enough shared contact.
        lost_track: too few shared contact pixels (object slid off the pad, contact lost).
        iterations: Gauss-Newton iterations run.
        shared_pixels: reference samples whose warp lies in the current contact.
        cost: mean squared normal residual over the shared samples at the solution.
        rejected: the quality check says the fit does not explain the target (``ok`` is
            then False and ``reason`` says why).
        reason: why the result is not ok ("" when it is).
        shared_curvature: shared curvature ratio of the fit (see the module docstring).
        noise_ratio: the fit's residual over the residual a correct fit leaves.
    """

    T_ref_cur: SE3
    ok: bool
    lost_track: bool
    iterations: int
    shared_pixels: int
    cost: float
    rejected: bool = False
    reason: str = ""
    shared_curvature: float = float("nan")
    noise_ratio: float = float("nan")


def _check_frame(
    normal: np.ndarray, depth: np.ndarray, mask: np.ndarray, shape: tuple[int, int] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate one (normal, depth, mask) triple; returns float/bool arrays."""
    normal = np.asarray(normal)
    depth = np.asarray(depth)
    mask = np.asarray(mask)
    if normal.ndim != 3 or normal.shape[2] != 3:
        raise ValueError(f"normal must have shape (H, W, 3), got {normal.shape}")
    hw = normal.shape[:2]
    if shape is not None and hw != shape:
        raise ValueError(f"normal has image size {hw}, the reference has {shape}")
    if depth.shape != hw:
        raise ValueError(f"depth must have shape {hw} (as normal), got {depth.shape}")
    if mask.shape != hw:
        raise ValueError(f"mask must have shape {hw} (as normal), got {mask.shape}")
    if mask.dtype != bool:
        if mask.dtype.kind not in "iu" or (mask.size and (mask.min() < 0 or mask.max() > 1)):
            raise ValueError(f"mask must be boolean (or 0/1 integers), got dtype {mask.dtype}")
        mask = mask.astype(bool)
    if normal.dtype.kind != "f" or depth.dtype.kind != "f":
        raise ValueError("normal and depth must be floating-point arrays")
    if not np.isfinite(normal).all():
        raise ValueError("normal contains NaN or infinite values")
    if not np.isfinite(depth).all():
        raise ValueError("depth contains NaN or infinite values")
    return normal, depth, mask


def _normal_noise_var(
    N: np.ndarray, Ns: np.ndarray, mask: np.ndarray, interior: np.ndarray
) -> float:
    """Per-component variance of the normal noise in a frame.

    Off the contact the gel is flat (true normal ``e_z``), so the in-plane components are
    pure noise there. When the contact fills (almost) the whole image, the high-pass part
    ``N - G_σ N`` of the contact interior is used instead (it slightly underestimates).
    A floor of ``1e-6`` (0.001 noise) keeps noise-free frames meaningful.
    """
    free = ~mask
    if free.sum() >= 1000:
        sub = N[free][::7, :2]  # a subsample is plenty
        var = float(np.mean(sub * sub))
    else:
        hp = (N - Ns)[interior][::7, :2]
        var = float(np.mean(hp * hp)) if hp.size else 0.0
    return max(var, 1e-6)


def _sample_python(
    q: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    normal: np.ndarray,
    mask: np.ndarray,
    depth: np.ndarray | None,
    H: int,
    W: int,
    inv_s: float,
    p_out: np.ndarray,
    normal_out: np.ndarray,
    depth_out: np.ndarray,
    shared_out: np.ndarray,
) -> int:
    """Warp the samples ``q`` (mm) by ``(R, t)`` and interpolate the frame there.

    Writes the warped points, the bilinearly interpolated normals and depth (in double;
    ``depth_out`` only when a ``depth`` map is given), and the shared flags (inside the
    image, and the interpolated contact mask > 0.5); returns the number of shared samples.
    The compiled ``_nfsample.sample`` computes the same (``tests/runtime/test_tactile.py``
    checks one against the other).
    """
    p = np.matmul(q, R.T, out=p_out)
    p += t
    c = p[:, 0] * inv_s + (W - 1) / 2.0
    r = p[:, 1] * inv_s + (H - 1) / 2.0
    inside = (c >= 0.0) & (c <= W - 1) & (r >= 0.0) & (r <= H - 1)
    c = np.clip(c, 0.0, W - 1.000001)
    r = np.clip(r, 0.0, H - 1.000001)
    c0 = c.astype(np.intp)
    r0 = r.astype(np.intp)
    fc = c - c0
    fr = r - r0
    i00 = r0 * W + c0
    idx = np.stack([i00, i00 + 1, i00 + W, i00 + W + 1])
    wts = np.stack([(1.0 - fc) * (1.0 - fr), fc * (1.0 - fr), (1.0 - fc) * fr, fc * fr])
    np.logical_and(inside, (mask.ravel()[idx] * wts).sum(axis=0) > 0.5, out=shared_out)
    corners = np.take(normal.reshape(-1, 3), idx, axis=0) * wts[..., None]  # in double
    corners.sum(axis=0, out=normal_out)
    if depth is not None:
        (depth.ravel()[idx] * wts).sum(axis=0, out=depth_out)
    return int(np.count_nonzero(shared_out))


try:  # the compiled sampler (built at install; optional, the same numbers)
    from costream_runtime.tactile._nfsample import sample as _sample_compiled
except ImportError:  # pragma: no cover - no C compiler at install
    _sample_compiled = None


def _sample(q, R, t, normal, mask, depth, H, W, inv_s, p_out, normal_out, depth_out, shared_out):
    """:func:`_sample_python`, compiled when available."""
    if _sample_compiled is None:
        return _sample_python(
            q, R, t, normal, mask, depth, H, W, inv_s, p_out, normal_out, depth_out, shared_out
        )
    return _sample_compiled(
        q, np.ascontiguousarray(R), t, normal, mask, depth, H, W, inv_s,
        p_out, normal_out, depth_out, shared_out,
    )  # fmt: skip


def _erode(mask: np.ndarray, k: int) -> np.ndarray:
    """Pixels of ``mask`` whose 4-neighbours at distances 1..k are in the mask too."""
    out = mask.copy()
    for _ in range(k):
        m = out.copy()
        m[1:, :] &= out[:-1, :]
        m[:-1, :] &= out[1:, :]
        m[:, 1:] &= out[:, :-1]
        m[:, :-1] &= out[:, 1:]
        out = m
    return out


class NormalFlowTracker:
    """Tracks the object's motion relative to a reference (nominal in-hand pose) frame.

    Quick start::

        tracker = NormalFlowTracker()
        tracker.set_reference(ref.normal, ref.depth, ref.mask)
        res = tracker.estimate(cur.normal, cur.depth, cur.mask, init=previous_T)
        if res.ok: slip = res.T_ref_cur

    Args:
        mm_per_pixel: pixel pitch of the sensor.
        n_samples: reference pixels used (sampled among the high-gradient half).
        max_iters: Gauss-Newton iteration cap.
        min_shared_pixels: absolute lost-track threshold.
        min_shared_fraction: lost-track threshold relative to the reference samples.
        erode_px: contact masks are eroded by this many pixels (the gel blur makes the
            rim of the patch non-rigid).
        damping: Levenberg-Marquardt damping relative to ``trace(JᵀJ) / 5``; keeps
            unobservable directions (a smooth cylinder's axis) at their initial value.
        seed: seed of the pixel sampling (deterministic estimates).
        grad_sigma_px: Gaussian smoothing (pixels) of the reference before its gradients
            are taken (noise robustness); the residuals use the unsmoothed maps.
        min_shared_curvature: quality check, least shared curvature ratio.
        max_noise_ratio: quality check, residual allowed over that of a correct fit.
        max_unexplained: quality check, residual allowed relative to the variance of
            the reference normals (either bound suffices to accept).
    """

    def __init__(
        self,
        mm_per_pixel: float = 0.0634,
        n_samples: int = 3000,
        max_iters: int = 50,
        min_shared_pixels: int = 10,
        seed: int = 0,
        *,
        min_shared_fraction: float = 0.1,
        erode_px: int = 5,
        damping: float = 1e-6,
        grad_sigma_px: float = 1.5,
        min_shared_curvature: float = 0.3,
        max_noise_ratio: float = 1.0,
        max_unexplained: float = 0.15,
    ) -> None:
        if not np.isfinite(mm_per_pixel) or mm_per_pixel <= 0:
            raise ValueError(f"mm_per_pixel must be positive, got {mm_per_pixel!r}")
        if n_samples < 5 or max_iters < 1 or min_shared_pixels < 5:
            raise ValueError("need n_samples >= 5, max_iters >= 1 and min_shared_pixels >= 5")
        if not 0.0 <= min_shared_fraction < 1.0 or erode_px < 0 or damping < 0:
            raise ValueError("need 0 <= min_shared_fraction < 1, erode_px >= 0, damping >= 0")
        self.mm_per_pixel = float(mm_per_pixel)
        self.n_samples = int(n_samples)
        self.max_iters = int(max_iters)
        self.min_shared_pixels = int(min_shared_pixels)
        self.min_shared_fraction = float(min_shared_fraction)
        self.erode_px = int(erode_px)
        self.damping = float(damping)
        self.grad_sigma_px = float(grad_sigma_px)
        self.min_shared_curvature = float(min_shared_curvature)
        self.max_noise_ratio = float(max_noise_ratio)
        self.max_unexplained = float(max_unexplained)
        self._rng = np.random.default_rng(seed)
        self._shape: tuple[int, int] | None = None

    # ---- reference ----------------------------------------------------------------------
    @property
    def has_reference(self) -> bool:
        return self._shape is not None

    @property
    def n_reference_samples(self) -> int:
        """Reference pixels in use (0 before :meth:`set_reference`)."""
        return 0 if self._shape is None else int(self._q.shape[0])

    @property
    def untrackable_reason(self) -> str:
        """Why the reference offers nothing to track ("" if it does, or before a reference).

        A contact whose normals are flat up to the noise (a smooth flat face covering the
        gel) has no relief: in-plane slip and the turn about the pad normal leave the
        image unchanged, so any estimate of them would be the starting guess.
        """
        if self._shape is None or self._relief_px >= _MIN_RELIEF_PX:
            return ""
        return (
            "no trackable relief: the contact's normals are flat up to the sensor noise "
            f"({self._relief_px} of {_MIN_RELIEF_PX} needed pixels lean beyond it: a smooth "
            "flat face covering the gel), so in-plane slip is unobservable"
        )

    def set_reference(
        self,
        normal: np.ndarray,
        depth: np.ndarray,
        mask: np.ndarray,
        noise_from: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Set the nominal in-hand frame and precompute samples and Jacobians.

        Args:
            normal, depth, mask: the reference frame.
            noise_from: ``(normal, mask)`` of an observed frame whose sensor noise the
                quality check and the relief count should assume, when the reference
                itself is a noise-free prediction (rendered at the nominal in-hand pose);
                None: the reference's own noise.

        Raises:
            ValueError: on malformed input or when the reference has too little contact.
        """
        normal, depth, mask = _check_frame(normal, depth, mask, None)
        H, W = mask.shape
        interior = _erode(mask, self.erode_px)
        n_in = int(interior.sum())
        if n_in < self.min_shared_pixels:
            raise ValueError(
                f"reference has {n_in} contact pixels after a {self.erode_px}-pixel erosion, "
                f"need at least {self.min_shared_pixels}: is the object touching the pad?"
            )
        s = self.mm_per_pixel
        N = normal.astype(float)
        # Gradients (Jacobian, sample scores) of the smoothed map; residuals use the raw
        # map, so the fixed point stays unbiased (a symmetric kernel's derivative is
        # uncorrelated with the centre pixel's noise).
        Ns = gaussian_filter(N, (self.grad_sigma_px, self.grad_sigma_px, 0.0), mode="nearest")
        dN_dy, dN_dx = np.gradient(Ns, s, axis=(0, 1))  # per mm
        lap = np.gradient(dN_dx, s, axis=1) + np.gradient(dN_dy, s, axis=0)
        score = (dN_dx**2 + dN_dy**2).sum(-1) + s * np.abs(lap).sum(-1)
        rows, cols = np.nonzero(interior)
        sc = score[rows, cols]
        if rows.size > self.n_samples:
            cand = np.nonzero(sc >= np.median(sc))[0]
            if cand.size < self.n_samples:
                cand = np.argsort(sc)[-self.n_samples :]
            pick = self._rng.choice(cand, self.n_samples, replace=False)
            rows, cols = rows[pick], cols[pick]
        x = (cols - (W - 1) / 2.0) * s
        y = (rows - (H - 1) / 2.0) * s
        z = -depth[rows, cols] * 1e3
        q = np.stack([x, y, z], axis=1)
        n = N[rows, cols]
        Gx, Gy = dN_dx[rows, cols], dN_dy[rows, cols]
        nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
        zero = np.zeros_like(nx)
        qx, qy, qz = q[:, 0:1], q[:, 1:2], q[:, 2:3]
        J = np.empty((q.shape[0], 3, 5))
        J[:, :, 0] = np.stack([zero, -nz, ny], axis=1) + qz * Gy
        J[:, :, 1] = np.stack([nz, zero, -nx], axis=1) - qz * Gx
        J[:, :, 2] = np.stack([-ny, nx, zero], axis=1) + qy * Gx - qx * Gy
        J[:, :, 3] = -Gx
        J[:, :, 4] = -Gy
        self._curv = np.abs(lap[rows, cols]).sum(-1)  # |κ| per sample (quality check)
        if noise_from is None:
            self._noise_var = _normal_noise_var(N, Ns, mask, interior)
        else:
            No = np.asarray(noise_from[0], dtype=float)
            mo = np.asarray(noise_from[1], dtype=bool)
            if No.shape != N.shape or mo.shape != mask.shape:
                raise ValueError("noise_from must be a frame of the reference's size")
            Nos = gaussian_filter(No, (self.grad_sigma_px, self.grad_sigma_px, 0.0), mode="nearest")
            self._noise_var = _normal_noise_var(No, Nos, mo, _erode(mo, self.erode_px))
        # Relief pixels: contact pixels whose smoothed normal leans away from the median
        # contact normal by more than 6 noise sigmas (the smoothing leaves 1 / (4 π σ_px²)
        # of the noise variance; a 2-D Gaussian exceeds 6 sigmas with p = 1.5e-8).
        n_xy = Ns[interior][:, :2]
        sd = np.sqrt(self._noise_var / (4.0 * np.pi * max(self.grad_sigma_px, 0.5) ** 2))
        lean = np.linalg.norm(n_xy - np.median(n_xy, axis=0), axis=1)
        self._relief_px = int(np.count_nonzero(lean > 6.0 * sd))
        self._shape = (H, W)
        self._q = q
        self._n = n
        self._J = J
        self._JtJ = np.einsum("ncj,nck->njk", J, J)
        self._lost_below = max(self.min_shared_pixels, self.min_shared_fraction * q.shape[0])
        self._observable_basis(q)

    def _observable_basis(self, q: np.ndarray) -> None:
        """Directions of ``ξ = (ω, v_x, v_y)`` the reference can see, for the solver.

        The eigenvectors of the mean ``JᵀJ`` over the samples, with the rotations scaled
        by the patch's RMS radius ``ρ`` (mm) so all five are motions in mm: one whose
        eigenvalue is below ``_MIN_OBSERVABLE_EIG`` (a normal change per mm at the noise
        floor) cannot be told from noise — along a straight edge or a smooth rod's axis —
        and Gauss-Newton steps are kept out of it, so the estimate does not random-walk
        there. ``self._P`` (5 x k, None when all are observable) spans the rest.
        """
        rho = max(float(np.sqrt(np.mean(q[:, 0] ** 2 + q[:, 1] ** 2))), self.mm_per_pixel)
        S = np.diag([rho, rho, rho, 1.0, 1.0])
        A = S @ self._JtJ.mean(axis=0) @ S
        ev, V = np.linalg.eigh(A)
        keep = ev >= _MIN_OBSERVABLE_EIG
        self._unobservable = [V[:, i] for i in np.flatnonzero(~keep)]
        # In the unscaled parameters: ξ = S ξ_s, and a subspace of ξ_s maps by S.
        self._P = None if keep.all() else np.linalg.qr(S @ V[:, keep])[0]

    @property
    def unobservable_directions(self) -> list[str]:
        """Named unobservable motions of the reference (dominant component of each)."""
        names = ["rx", "ry", "rz", "x", "y"]
        return [names[int(np.argmax(np.abs(v)))] for v in getattr(self, "_unobservable", [])]

    # ---- tracking -----------------------------------------------------------------------
    def estimate(
        self,
        normal: np.ndarray,
        depth: np.ndarray,
        mask: np.ndarray,
        init: SE3 | None = None,
    ) -> TrackResult:
        """Estimate ``T_ref_cur`` for the current frame (see the module docstring).

        Args:
            normal, depth, mask: the current frame (same image size as the reference;
                depth in metres).
            init: starting guess, e.g. the previous estimate (warm start); identity if None.

        Raises:
            ValueError: on malformed input, or before :meth:`set_reference`.
        """
        if self._shape is None:
            raise ValueError("call set_reference() before estimate()")
        normal, depth, mask = _check_frame(normal, depth, mask, self._shape)
        if init is not None and not isinstance(init, SE3):
            raise ValueError(f"init must be an SE3 or None, got {type(init).__name__}")
        H, W = self._shape
        init_T = SE3.identity() if init is None else init
        R = np.array(init_T.rotation)
        t = np.array(init_T.translation) * 1e3
        t[2] = 0.0
        interior = _erode(mask, self.erode_px)
        if not interior.any():
            return TrackResult(init_T, False, True, 0, 0, float("nan"))
        if normal.dtype not in (np.float32, np.float64):
            normal = normal.astype(float)
        normal = np.ascontiguousarray(normal)
        depth = np.ascontiguousarray(depth, dtype=float)
        q, n_ref = self._q, self._n
        n_q = q.shape[0]
        J_rows = self._J.reshape(-1, 5)
        JtJ = self._JtJ.reshape(-1, 25)
        inv_s = 1.0 / self.mm_per_pixel
        p, v = np.empty((n_q, 3)), np.empty((n_q, 3))
        d, shared = np.empty(n_q), np.empty(n_q, dtype=bool)

        def sample(R: np.ndarray, t: np.ndarray, depth_map: np.ndarray | None = None) -> int:
            """Warp the samples, interpolate the current frame there (into p, v, d,
            shared); returns the number of shared samples."""
            return _sample(q, R, t, normal, interior, depth_map, H, W, inv_s, p, v, d, shared)

        converged = False
        it = 0
        best = (np.inf, R, t)
        for it in range(1, self.max_iters + 1):
            m = sample(R, t)
            if m < self._lost_below:
                return TrackResult(init_T, False, True, it, m, float("nan"))
            wgt = shared.astype(float)
            res = v @ R
            res -= n_ref
            res *= wgt[:, None]
            A = (wgt @ JtJ).reshape(5, 5)
            g = J_rows.T @ res.ravel()
            cost_k = float(np.einsum("nc,nc->", res, res)) / m
            if cost_k < best[0]:
                best = (cost_k, R, t)
            A[np.diag_indices(5)] += self.damping * np.trace(A) / 5.0 + 1e-12
            if self._P is None:
                xi = np.linalg.solve(A, g)
            else:  # Gauss-Newton restricted to the observable directions
                P = self._P
                xi = P @ np.linalg.solve(P.T @ A @ P, P.T @ g)
            w, vxy = xi[:3], xi[3:]
            nw, nv = float(np.linalg.norm(w)), float(np.linalg.norm(vxy))
            if nw > _MAX_STEP_ROT_RAD:
                w = w * (_MAX_STEP_ROT_RAD / nw)
            if nv > _MAX_STEP_TRANS_MM:
                vxy = vxy * (_MAX_STEP_TRANS_MM / nv)
            dT = SE3.exp([vxy[0], vxy[1], 0.0, w[0], w[1], w[2]])
            t = R @ dT.translation + t
            R = R @ dT.rotation
            t[2] = 0.0
            if nw < _CONV_ROT_RAD and nv < _CONV_TRANS_MM:
                converged = True
                break
        if not converged:  # oscillating at the noise floor: keep the best iterate
            R, t = best[1], best[2].copy()
        # Re-orthonormalise, then recover t_z from the depth discrepancy.
        R = so3_exp(SE3.from_rotation(R).log()[3:])
        m = sample(R, t, depth)
        if m < self._lost_below:
            return TrackResult(init_T, False, True, it, m, float("nan"))
        d_obs_mm = d[shared] * 1e3
        t[2] = float(np.mean(-d_obs_mm - p[shared, 2]))
        res = v[shared] @ R - n_ref[shared]
        cost = float(np.mean(np.einsum("nc,nc->n", res, res)))
        T = SE3(R, t * 1e-3)
        scr, noise_ratio, reason = self._quality(shared, cost)
        rejected = bool(reason)
        if not converged and not rejected:
            reason = f"no convergence in {it} iterations"
        return TrackResult(
            T, converged and not rejected, False, it, m, cost, rejected, reason, scr, noise_ratio
        )

    def _quality(self, shared: np.ndarray, cost: float) -> tuple[float, float, str]:
        """``(shared curvature ratio, noise ratio, reason)``; reason "" if the fit passes."""
        total = float(self._curv.sum())
        scr = float(self._curv[shared].sum()) / total if total > 0.0 else 1.0
        noise_ratio = cost / (6.0 * self._noise_var)
        if scr < self.min_shared_curvature:
            return (
                scr,
                noise_ratio,
                (f"shared curvature ratio {scr:.2f} < {self.min_shared_curvature:g}"),
            )
        if noise_ratio > self.max_noise_ratio:
            nr = self._n[shared]
            var = float(np.mean(np.sum((nr - nr.mean(axis=0)) ** 2, axis=1)))
            if cost > self.max_unexplained * var:
                return (
                    scr,
                    noise_ratio,
                    (
                        f"fit leaves {noise_ratio:.1f}x the noise residual and explains "
                        f"{max(0.0, 1.0 - cost / var) * 100:.0f} % of the reference's normal "
                        f"variation (< {(1.0 - self.max_unexplained) * 100:.0f} %)"
                    ),
                )
        return scr, noise_ratio, ""
