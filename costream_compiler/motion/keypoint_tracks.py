"""Keypoint-track lifting: 3D tracks of the manipulated object → TCP motion in the task frame.

The predictive behaviour (paper, "Predictive behavior") lifts the keypoint tracks of an
imagined video to an object-centric reference relative to the anchor ``T_W_I``. Here the
tracks come from a file; any tracker that writes this format can feed the compiler.

File format (``.json`` or ``.npz``, same keys; ``T`` frames, ``N`` keypoints):

* ``t_s`` — ``(T,)`` frame times in seconds, strictly increasing (T >= 2);
* ``points_m`` — ``(T, N, 3)`` keypoint positions in metres, in the world (camera
  calibrated to world) frame; entries of invisible points may be ``NaN`` (``null`` in JSON);
* ``visible`` — ``(T, N)`` booleans (optional: if absent, a point is visible where finite);
* optional ``frame`` (a name, e.g. ``"world"``) and ``description`` strings.

Every frame needs at least 3 visible points; visible entries must be finite.

Method, for frame ``k`` with object motion ``D_k`` (world, relative to frame 0) so that
``p_k^i ≈ D_k p_ref^i``:

0. **Reference frame**: the frame with most visible points; frames are chained forward,
   then backward from it.
1. **Robust rigid fit** (no scale): RANSAC over 3-point sets (exhaustive when N <= 8,
   64 seeded draws otherwise) scored by inliers ``|D p_ref − p_k| < inlier_threshold_m``,
   refined by weighted Kabsch (Umeyama without scale; ``R = V diag(1, 1, det(VUᵀ)) Uᵀ``
   from the SVD of the weighted cross-covariance) on the inliers, three times.
2. **Reference shape**: first from frame 0, points first seen later are mapped back with
   ``D_k⁻¹``; then refined as the per-point median of ``D_k⁻¹ p_k`` over all visible
   frames, and every frame refitted. A frame with only 3 consistent points cannot be
   checked (any 3 points fit exactly): it takes its pose by SE(3) interpolation between
   the nearest frames with >= 4 inliers. Finally ``D_k ← D_k S_0⁻¹`` with ``S_0`` the
   smoothed (step 4) fit of frame 0, so ``D_0 ≈ I`` without frame 0's own noise.
3. **Expression in I**: ``T_I_tcp(k) = T_W_I⁻¹ · D_k · T_W_obj0 · T_obj_tcp`` (with
   ``T_obj_tcp`` the grasp, TCP in the object frame; identity gives the object's motion).
4. **Smoothing**: local quadratic least squares (Savitzky–Golay with the frame times) on
   positions and on rotation vectors ``log(R_k⁻¹ R_j)`` over ``±half_window`` frames.
5. Optional **time scaling** so that the frame-to-frame speeds respect ``MotionLimits``
   (speeds only; the samples are interpolated linearly, so accelerations are impulsive).

The result is a :class:`Motion` whose samples are the (smoothed) frames, times from 0.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from costream_compiler.errors import EXIT_INVALID_INPUT, CostreamError
from costream_compiler.motion.timing import MotionLimits
from costream_compiler.motion.trajectory import Motion
from costream_plan.quat import qconj, qexp, qlog, qmul, sign_continuous
from costream_plan.se3 import SE3, matrix_to_quat_wxyz

MIN_VISIBLE_POINTS = 3


class TrackFileError(CostreamError, ValueError):
    """A keypoint-track file (or array set) is unusable; says which file and what is wrong."""

    exit_code = EXIT_INVALID_INPUT

    def __init__(self, source: str, message: str, frame: int | None = None) -> None:
        self.source = source
        self.frame = frame
        super().__init__(f"{source}: {message}")


@dataclass(frozen=True, eq=False)
class KeypointTracks:
    """Validated keypoint tracks (see the module docstring for the format)."""

    t_s: np.ndarray
    points_m: np.ndarray
    visible: np.ndarray
    source: str = "<arrays>"

    @classmethod
    def from_arrays(
        cls,
        t_s: Sequence[float] | np.ndarray,
        points_m: np.ndarray | Sequence[Sequence[Sequence[float]]],
        visible: np.ndarray | Sequence[Sequence[bool]] | None = None,
        source: str = "<arrays>",
    ) -> KeypointTracks:
        """Validate and build; raises :class:`TrackFileError` naming ``source``."""

        def fail(msg: str, frame: int | None = None) -> TrackFileError:
            return TrackFileError(source, msg, frame)

        try:
            t = np.asarray(t_s, dtype=float)
            P = np.asarray(points_m, dtype=float)
        except (TypeError, ValueError) as e:
            raise fail(f"t_s / points_m are not numeric arrays ({e})") from None
        if t.ndim != 1 or len(t) < 2:
            raise fail(f"t_s has shape {t.shape}; expected (T,) with T >= 2 frames")
        if P.ndim != 3 or P.shape[0] != len(t) or P.shape[2] != 3:
            raise fail(
                f"points_m has shape {P.shape}; expected (T, N, 3) with T = len(t_s) = {len(t)}"
            )
        if visible is None:
            V = np.all(np.isfinite(P), axis=2)
        else:
            V = np.asarray(visible)
            if V.shape != P.shape[:2]:
                raise fail(f"visible has shape {V.shape}; expected (T, N) = {P.shape[:2]}")
            if V.dtype != bool:
                if not np.all(np.isin(V, (0, 1))):
                    raise fail("visible must hold booleans (true/false or 0/1)")
                V = V.astype(bool)
        if not np.all(np.isfinite(t)):
            raise fail(f"t_s has NaN/inf at frame {int(np.flatnonzero(~np.isfinite(t))[0])}")
        bad_t = np.flatnonzero(np.diff(t) <= 0.0)
        if len(bad_t):
            k = int(bad_t[0]) + 1
            raise fail(
                f"t_s must increase strictly: t_s[{k}] = {t[k]} <= t_s[{k - 1}] = {t[k - 1]}", k
            )
        bad = V & ~np.all(np.isfinite(P), axis=2)
        if np.any(bad):
            k, i = (int(v) for v in np.argwhere(bad)[0])
            raise fail(f"points_m has NaN/inf at visible entry: frame {k}, point {i}", k)
        with np.errstate(invalid="ignore"):
            far = V & np.any(np.abs(P) > MAX_TRACK_COORD_M, axis=2)
        if np.any(far):
            k, i = (int(v) for v in np.argwhere(far)[0])
            raise fail(
                f"points_m at frame {k}, point {i} is {P[k, i].tolist()} m; every coordinate "
                f"must be within ±{MAX_TRACK_COORD_M:g} m",
                k,
            )
        counts = V.sum(axis=1)
        few = np.flatnonzero(counts < MIN_VISIBLE_POINTS)
        if len(few):
            k = int(few[0])
            raise fail(
                f"frame {k} (t = {t[k]:.4f} s) has {int(counts[k])} visible points; "
                f"need at least {MIN_VISIBLE_POINTS}",
                k,
            )
        P = np.where(V[:, :, None], P, np.nan)
        return cls(t, P, V, source)

    @property
    def n_frames(self) -> int:
        return len(self.t_s)

    @property
    def n_points(self) -> int:
        return self.points_m.shape[1]


#: Largest |coordinate| of a keypoint, m (the task schema's position bound, see
#: costream_compiler/schema/bounds.py: a table-top scene is a few metres across).
MAX_TRACK_COORD_M = 3.0
#: Largest JSON track file read (a 60 s track of 20 points at 1 kHz is ~30 MB).
MAX_TRACK_BYTES = 64_000_000


def load_tracks(path: str | Path) -> KeypointTracks:
    """Read and validate a ``.json`` or ``.npz`` track file (:class:`TrackFileError` if bad)."""
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise TrackFileError(src, "no such file")
    suffix = path.suffix.lower()
    if suffix == ".json":
        from costream_plan.safe_io import SafeIOError, read_text_file

        try:
            data = json.loads(read_text_file(path, what="track file", max_bytes=MAX_TRACK_BYTES))
        except SafeIOError as e:
            raise TrackFileError(src, e.message) from None
        except (json.JSONDecodeError, RecursionError) as e:
            raise TrackFileError(src, f"not valid JSON ({e})") from None
        if not isinstance(data, dict):
            raise TrackFileError(src, "expected a JSON object with keys t_s, points_m, visible")
        get = data.get
        keys = set(data)
    elif suffix == ".npz":
        try:
            npz = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise TrackFileError(src, f"not a readable .npz archive ({e})") from None
        keys = set(npz.files)

        def get(k: str, default: object = None) -> object:
            return npz[k] if k in npz.files else default

    else:
        raise TrackFileError(src, f"unknown extension {path.suffix!r}; valid: .json, .npz")
    missing = [k for k in ("t_s", "points_m") if k not in keys]
    if missing:
        raise TrackFileError(src, f"missing key(s) {', '.join(missing)}")
    points = get("points_m")
    if suffix == ".json":
        points = _json_points(points, src)
    return KeypointTracks.from_arrays(get("t_s"), points, get("visible"), source=src)


def _json_points(points: object, src: str) -> np.ndarray:
    """JSON ``points_m`` with ``null`` for unseen points → float array with NaN."""
    if not isinstance(points, list):
        raise TrackFileError(src, "points_m must be a list of frames of [x, y, z] points")
    try:
        return np.array(
            [[[np.nan] * 3 if p is None else p for p in frame] for frame in points], dtype=float
        )
    except (TypeError, ValueError):
        raise TrackFileError(
            src, "points_m must be a (T, N, 3) nested list of numbers (null for unseen points)"
        ) from None


def save_tracks(tracks: KeypointTracks, path: str | Path, description: str = "") -> None:
    """Write tracks as ``.json`` (invisible points as ``null``, 6 decimals) or ``.npz``."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        np.savez(path, t_s=tracks.t_s, points_m=tracks.points_m, visible=tracks.visible)
        return
    pts = [
        [
            [round(float(v), 6) for v in p] if vis else None
            for p, vis in zip(frame, vis_row, strict=True)
        ]
        for frame, vis_row in zip(tracks.points_m, tracks.visible, strict=True)
    ]
    doc = {
        "format": "costream.keypoint_tracks/1",
        "frame": "world",
        "description": description,
        "t_s": [round(float(t), 6) for t in tracks.t_s],
        "points_m": pts,
        "visible": tracks.visible.tolist(),
    }
    path.write_text(json.dumps(doc, separators=(",", ":")) + "\n", encoding="utf-8")


# ---- rigid fitting ---------------------------------------------------------------------
def kabsch(
    A: np.ndarray, B: np.ndarray, w: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least-squares rigid transform ``(R, t)`` with ``B ≈ R A + t`` (no scale)."""
    w = np.ones(len(A)) if w is None else np.asarray(w, dtype=float)
    ws = w / w.sum()
    ca, cb = ws @ A, ws @ B
    H = (A - ca).T @ ((B - cb) * ws[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cb - R @ ca


def robust_rigid_fit(
    A: np.ndarray,
    B: np.ndarray,
    inlier_threshold_m: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RANSAC + Kabsch refinement: ``(R, t, inlier_mask)``; fewer than 3 inliers → all points."""
    n = len(A)
    if n <= 8:
        triples: Sequence[tuple[int, ...]] = list(itertools.combinations(range(n), 3))
    else:
        triples = [tuple(rng.choice(n, 3, replace=False)) for _ in range(64)]
    best: tuple[int, float] = (-1, math.inf)
    best_mask = np.ones(n, dtype=bool)
    for tri in triples:
        idx = list(tri)
        a = A[idx]
        if np.linalg.norm(np.cross(a[1] - a[0], a[2] - a[0])) < 1e-9:
            continue  # collinear
        R, t = kabsch(a, B[idx])
        r = np.linalg.norm(A @ R.T + t - B, axis=1)
        mask = r < inlier_threshold_m
        score = (int(mask.sum()), float(np.sum(np.minimum(r, inlier_threshold_m))))
        if score[0] > best[0] or (score[0] == best[0] and score[1] < best[1]):
            best, best_mask = score, mask
            if score[0] == n and n > 3:
                break  # every point agrees: nothing better to find
    mask = best_mask if best_mask.sum() >= 3 else np.ones(n, dtype=bool)
    for _ in range(3):
        R, t = kabsch(A[mask], B[mask])
        r = np.linalg.norm(A @ R.T + t - B, axis=1)
        new = r < inlier_threshold_m
        if new.sum() < 3 or np.array_equal(new, mask):
            break
        mask = new
    return R, t, mask


def estimate_object_motion(
    tracks: KeypointTracks, inlier_threshold_m: float = 0.005, seed: int = 0
) -> list[SE3]:
    """Rigid motions ``D_k`` (world, ``p_k ≈ D_k p_0``) of the tracked object, ``D_0 ≈ I``."""
    rng = np.random.default_rng(seed)
    P, V = tracks.points_m, tracks.visible
    T = V.shape[0]
    # Reference: the frame that sees most points; chain forward, then backward from it.
    k_ref = int(np.argmax(V.sum(axis=1)))
    ref = np.where(V[k_ref][:, None], P[k_ref], np.nan)
    has_ref = V[k_ref].copy()
    D: dict[int, tuple[np.ndarray, np.ndarray]] = {k_ref: (np.eye(3), np.zeros(3))}
    for k in [*range(k_ref + 1, T), *range(k_ref - 1, -1, -1)]:
        use = V[k] & has_ref
        if use.sum() < MIN_VISIBLE_POINTS:
            raise TrackFileError(
                tracks.source,
                f"frame {k}: only {int(use.sum())} visible points were also seen in the "
                f"frames before it (chained from frame {k_ref}); need at least "
                f"{MIN_VISIBLE_POINTS}",
                k,
            )
        R, t, _ = robust_rigid_fit(ref[use], P[k][use], inlier_threshold_m, rng)
        D[k] = (R, t)
        new = V[k] & ~has_ref
        ref[new] = (P[k][new] - t) @ R  # R^T (p - t)
        has_ref |= new
    # Refine the reference shape: per-point median over all frames, then refit.
    back = np.stack([(P[k] - D[k][1]) @ D[k][0] for k in range(T)])  # (T, N, 3)
    ref = np.nanmedian(np.where(V[:, :, None], back, np.nan), axis=0)
    out: list[SE3] = []
    n_inliers = np.zeros(T, dtype=int)
    for k in range(T):
        R, t, mask = robust_rigid_fit(ref[V[k]], P[k][V[k]], inlier_threshold_m, rng)
        out.append(SE3(R, t))
        n_inliers[k] = int(mask.sum())
    # With 3 consistent points nothing can vouch for them (any 3 points fit exactly):
    # such frames get weight 0 and are filled by the local fit of their neighbours.
    t = tracks.t_s
    weights = (n_inliers >= MIN_VISIBLE_POINTS + 1).astype(float)
    pos = np.array([o.translation for o in out])
    quat = sign_continuous(np.array([o.quat_wxyz for o in out]))
    # Temporal check: a frame whose fit moves its visible points more than twice the
    # inlier threshold away from the prediction of its neighbours was fooled (e.g. 2 of
    # 4 points were outliers): drop it too.
    if weights.sum() >= 6:
        for k in np.flatnonzero(weights > 0.0):
            w_loo = weights.copy()
            w_loo[k] = 0.0
            p_hat, q_hat = _local_fit(k, t - t[0], pos, quat, w_loo, 3, 5)
            T_hat = SE3.from_pos_quat(p_hat, q_hat)
            pts = ref[V[k]]
            if np.max(np.linalg.norm(out[k] @ pts - T_hat @ pts, axis=1)) > 2 * inlier_threshold_m:
                weights[k] = 0.0
    if 0 < weights.sum() < T:
        pos, quat = smooth_poses(t - t[0], pos, quat, half_window=0, weights=weights)
        out = [SE3.from_pos_quat(p, q) for p, q in zip(pos, quat, strict=True)]
    # Express relative to frame 0, using a smoothed estimate of frame 0's pose.
    p0, q0 = smooth_poses(t - t[0], pos, quat, half_window=3)
    S0_inv = SE3.from_pos_quat(p0[0], q0[0]).inverse()
    return [o @ S0_inv for o in out]


# ---- smoothing -------------------------------------------------------------------------
def _local_fit(
    k: int,
    t_s: np.ndarray,
    pos: np.ndarray,
    quat_wxyz: np.ndarray,
    w_all: np.ndarray,
    half_window: int,
    need: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Value at ``t_k`` of the weighted local polynomial fit (see :func:`smooth_poses`)."""
    n = len(t_s)
    good = np.flatnonzero(w_all > 0.0)
    h = max(half_window, 1)
    while True:
        lo, hi = max(0, k - h), min(n, k + h + 1)
        idx = np.arange(lo, hi)[w_all[lo:hi] > 0.0]
        if len(idx) >= min(need, len(good)):
            break
        h += 1
    base = int(good[np.argmin(np.abs(good - k))])
    dt = t_s[idx] - t_s[k]
    extrapolating = k < idx[0] or k > idx[-1]
    deg = min(1 if extrapolating else 2, len(idx) - 1)
    sw = np.sqrt(w_all[idx])[:, None]
    X = np.vander(dt, deg + 1, increasing=True) * sw
    w_rel = qlog(qmul(qconj(quat_wxyz[base]), quat_wxyz[idx]))
    Y = np.hstack([pos[idx], w_rel]) * sw
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
    return coef[0, :3], qmul(quat_wxyz[base], qexp(coef[0, 3:]))


def smooth_poses(
    t_s: np.ndarray,
    pos: np.ndarray,
    quat_wxyz: np.ndarray,
    half_window: int = 3,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Local quadratic least-squares smoothing of positions and rotations (log space).

    Frame ``k`` is replaced by the value at ``t_k`` of a weighted quadratic fit over the
    frames ``k ± half_window``; rotations are fitted as ``log(R_b⁻¹ R_j)`` about the
    nearest frame ``b`` of positive weight. Frames of weight 0 are ignored by the fits
    and always replaced (the window widens until it holds 5 frames of positive weight;
    the fit is linear where it extrapolates); with ``half_window = 0`` only those are
    replaced.
    """
    n = len(t_s)
    w_all = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    P_out = pos.copy()
    Q_out = quat_wxyz.copy()
    if not np.any(w_all > 0.0) or n < 2:
        return P_out, Q_out
    for k in range(n):
        if half_window <= 0 and w_all[k] > 0.0:
            continue
        need = 3 if w_all[k] > 0.0 else 5  # a filled frame gets more support
        P_out[k], Q_out[k] = _local_fit(k, t_s, pos, quat_wxyz, w_all, half_window, need)
    return P_out, Q_out


def lift_tracks(
    tracks: KeypointTracks,
    T_W_I: SE3,
    T_W_obj0: SE3,
    T_obj_tcp: SE3 | None = None,
    half_window: int = 3,
    inlier_threshold_m: float = 0.005,
    limits: MotionLimits | None = None,
) -> Motion:
    """TCP (or, without ``T_obj_tcp``, object) motion in the task frame from keypoint tracks.

    Args:
        tracks: Validated tracks (see :func:`load_tracks`).
        T_W_I: The stage's task-frame anchor.
        T_W_obj0: Object pose in the world at frame 0.
        T_obj_tcp: TCP pose in the object frame (the grasp); ``None`` = identity.
        half_window: Smoothing half-width in frames (0 = no smoothing).
        inlier_threshold_m: RANSAC inlier distance.
        limits: If given, times are stretched uniformly so frame-to-frame linear and
            angular speeds stay within ``limits`` (accelerations are not checked).
    """
    D = estimate_object_motion(tracks, inlier_threshold_m)
    T_I_W = T_W_I.inverse()
    T_obj_tcp = SE3.identity() if T_obj_tcp is None else T_obj_tcp
    poses = [T_I_W @ Dk @ T_W_obj0 @ T_obj_tcp for Dk in D]
    pos = np.array([p.translation for p in poses])
    quat = np.array([matrix_to_quat_wxyz(p.rotation) for p in poses])
    quat = sign_continuous(quat)
    t = tracks.t_s - tracks.t_s[0]
    pos, quat = smooth_poses(t, pos, quat, half_window)
    if limits is not None:
        dt = np.diff(t)
        v = np.linalg.norm(np.diff(pos, axis=0), axis=1) / dt
        w = np.linalg.norm(qlog(qmul(qconj(quat[:-1]), quat[1:])), axis=1) / dt
        factor = max(1.0, float(v.max()) / limits.v_max_mps, float(w.max()) / limits.w_max_radps)
        t = t * factor
    return Motion.from_samples(t, pos, quat, label="keypoint_tracks")


# ---- synthetic tracks (tests, examples) --------------------------------------------------
def synthesize_tracks(
    object_motion: Callable[[float], SE3],
    keypoints_obj_m: np.ndarray,
    T_W_obj0: SE3,
    t_s: np.ndarray,
    noise_m: float = 0.0,
    occlusion_fraction: float = 0.0,
    outlier_fraction: float = 0.0,
    outlier_offset_m: float = 0.05,
    seed: int = 0,
) -> KeypointTracks:
    """Tracks of keypoints (object frame) under a known motion, with noise/occlusion/outliers.

    ``object_motion(t)`` is ``D(t)``, the object's motion in the world relative to
    ``t = t_s[0]`` (so the object pose is ``D(t) T_W_obj0``). Occlusion hides random
    entries (keeping >= 3 per frame); outliers displace random visible entries by
    ``outlier_offset_m`` in a random direction. Deterministic for a given ``seed``.
    """
    rng = np.random.default_rng(seed)
    K = np.asarray(keypoints_obj_m, dtype=float)
    T, N = len(t_s), len(K)
    P = np.stack([(object_motion(float(t)) @ T_W_obj0) @ K for t in t_s])
    P = P + rng.normal(0.0, noise_m, P.shape) if noise_m > 0 else P
    V = rng.random((T, N)) >= occlusion_fraction
    for k in range(T):
        while V[k].sum() < MIN_VISIBLE_POINTS:
            V[k, rng.integers(N)] = True
    out = (rng.random((T, N)) < outlier_fraction) & V
    d = rng.normal(size=(T, N, 3))
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    P = np.where(out[:, :, None], P + outlier_offset_m * d, P)
    return KeypointTracks.from_arrays(t_s, np.where(V[:, :, None], P, np.nan), V, "<synthetic>")
