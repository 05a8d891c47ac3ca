"""Simulated GelSight Mini: normal, depth and contact maps of a held object.

Sensor frame ``s`` (all poses below are ``T_sensor_*``): origin at the centre of the
undeformed gel surface, ``x`` along image columns, ``y`` along image rows, ``z`` pointing
out of the gel toward the object. Pixel ``(row, col)`` sees the vertical line through

    x = (col - (W - 1) / 2) * s,    y = (row - (H - 1) / 2) * s,     s = 0.0634 mm / px.

Image model (all analytic, vectorised):

1. ``h(x, y)``: the lowest point of the object's surface on each vertical line (a ray cast
   along ``+z`` against the exact cylinder or box, with the texture relief applied as a
   displaced surface solved by fixed-point iteration, so the relief moves rigidly with
   the object).
2. The physics engine's contact penetration is microns, the real gel indents 0.3-1 mm
   under a 70 N grasp, so the object is pushed ``indentation_m`` into the gel:
   ``penetration = max(0, indentation_m - h)``.
3. Gel elasticity: ``depth = G_sigma * penetration`` (Gaussian blur, ``sigma`` in pixels).
4. The deformed gel surface is ``z_g = -depth``; its unit normal (pointing out of the gel,
   toward the object, as the real pipeline's normal map) is
   ``n = (d depth/dx, d depth/dy, 1) / ||.||`` (central differences, metres). In contact
   this is the negated outward normal of the object, so it rotates with the object.
5. ``mask = depth > mask_threshold_m``; optional Gaussian noise on the normals
   (renormalised) and on the depth.

The contact geometry seen by the sensor is therefore the object moved by
``S = T_z(-indentation_m)``. :func:`contact_motion` gives the rigid motion of that
geometry between two object poses (the ground truth of
:class:`costream_runtime.tactile.normalflow.NormalFlowTracker`), and
:func:`object_motion_from_contact` maps an estimate back to a change of ``T_sensor_obj``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from typing import Protocol

import numpy as np
from scipy.ndimage import gaussian_filter

from costream_compiler.se3 import SE3

__all__ = [
    "GELSIGHT_MINI",
    "BoxShape",
    "CylinderShape",
    "GelSightSpec",
    "HelicalFlutes",
    "Knurl",
    "Shape",
    "TactileFrame",
    "Texture",
    "contact_motion",
    "object_motion_from_contact",
    "render",
]

_BIG = 1e9  # "no hit" height (m)
_EPS = 1e-12


@dataclass(frozen=True)
class GelSightSpec:
    """Sensor geometry: image size (pixels), pixel pitch and frame rate."""

    width_px: int = 320
    height_px: int = 240
    mm_per_pixel: float = 0.0634
    rate_hz: float = 25.0

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(H, W)``."""
        return (self.height_px, self.width_px)

    def pixel_grid_m(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x_m, y_m)`` of every pixel, each of shape ``(H, W)`` (read-only, cached)."""
        return _pixel_grid(self.width_px, self.height_px, self.mm_per_pixel)


GELSIGHT_MINI = GelSightSpec()


@cache
def _pixel_grid(w: int, h: int, mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    s = mm_per_px * 1e-3
    x = (np.arange(w) - (w - 1) / 2.0) * s
    y = (np.arange(h) - (h - 1) / 2.0) * s
    X, Y = np.meshgrid(x, y)
    X.flags.writeable = False
    Y.flags.writeable = False
    return X, Y


# ---- textures ---------------------------------------------------------------------------
class Texture(Protocol):
    """Surface relief: depth (m, >= 0, into the material) at surface coordinates.

    ``u_m, v_m`` are surface coordinates in metres: on a cylinder ``u = r θ`` (arc length,
    ``θ = atan2(y, x)`` in the object frame) and ``v = z``; on a box face the two local
    coordinates tangent to the face. ``circumference_m`` is ``2 π r`` on a cylinder and
    ``None`` on a flat face.
    """

    def relief_m(
        self, u_m: np.ndarray, v_m: np.ndarray, circumference_m: float | None
    ) -> np.ndarray: ...


def _groove(phase: np.ndarray, width_frac: float) -> np.ndarray:
    """Raised-cosine groove profile in [0, 1] of a periodic phase (period 1)."""
    a = np.abs(phase - np.round(phase)) * (2.0 / width_frac)
    return np.where(a < 1.0, 0.5 * (1.0 + np.cos(np.pi * np.minimum(a, 1.0))), 0.0)


@dataclass(frozen=True)
class HelicalFlutes:
    """Helical flutes of a drill bit (cylinders only).

    The groove phase is ``n_starts (θ / 2π - z / lead_m)``: ``n_starts`` grooves, each
    advancing ``lead_m`` along the axis per turn; helix angle ``atan(2π r / lead)``.
    A helix alone is invariant under the screw motion (turn by α about the axis while
    advancing ``α lead / 2π``), so that motion is unobservable on a fluted body; the flute
    run-out to the smooth shank (``z < runout_z_m``, depth ramping in over
    ``runout_len_m``) breaks the symmetry, as on a real bit held near its shank.
    """

    lead_m: float = 0.045
    depth_m: float = 2.5e-4
    n_starts: int = 2
    width_frac: float = 0.35
    runout_z_m: float | None = None
    runout_len_m: float = 2.0e-3

    def __post_init__(self) -> None:
        _require_positive(lead_m=self.lead_m, depth_m=self.depth_m, runout_len_m=self.runout_len_m)
        if self.n_starts < 1 or not 0.0 < self.width_frac <= 1.0:
            raise ValueError("HelicalFlutes needs n_starts >= 1 and 0 < width_frac <= 1")

    def helix_angle_deg(self, radius_m: float) -> float:
        """Angle between a flute and the axis for a bit of this radius."""
        return float(np.degrees(np.arctan2(2.0 * np.pi * radius_m, self.lead_m)))

    def relief_m(
        self, u_m: np.ndarray, v_m: np.ndarray, circumference_m: float | None
    ) -> np.ndarray:
        if circumference_m is None:
            raise ValueError("HelicalFlutes applies to a CylinderShape only")
        phase = self.n_starts * (u_m / circumference_m - v_m / self.lead_m)
        relief = self.depth_m * _groove(phase, self.width_frac)
        if self.runout_z_m is not None:
            a = np.clip((v_m - self.runout_z_m) / self.runout_len_m, 0.0, 1.0)
            relief *= 0.5 - 0.5 * np.cos(np.pi * a)
        return relief


@dataclass(frozen=True)
class Knurl:
    """Diamond knurl: two families of grooves at ``±angle_deg`` to the ``u`` axis.

    On a cylinder the pitch along ``u`` is rounded so the pattern closes around the
    circumference (no seam).
    """

    pitch_m: float = 1.0e-3
    depth_m: float = 1.5e-4
    angle_deg: float = 30.0
    width_frac: float = 0.5

    def __post_init__(self) -> None:
        _require_positive(pitch_m=self.pitch_m, depth_m=self.depth_m)
        if not 0.0 < self.angle_deg < 90.0 or not 0.0 < self.width_frac <= 1.0:
            raise ValueError("Knurl needs 0 < angle_deg < 90 and 0 < width_frac <= 1")

    def relief_m(
        self, u_m: np.ndarray, v_m: np.ndarray, circumference_m: float | None
    ) -> np.ndarray:
        a = np.radians(self.angle_deg)
        ku = np.cos(a) / self.pitch_m
        if circumference_m is not None:
            ku = max(1.0, np.round(circumference_m * ku)) / circumference_m
        kv = np.sin(a) / self.pitch_m
        g = np.maximum(
            _groove(ku * u_m + kv * v_m, self.width_frac),
            _groove(ku * u_m - kv * v_m, self.width_frac),
        )
        return self.depth_m * g


# ---- shapes -----------------------------------------------------------------------------
class Shape(Protocol):
    """Object geometry that can be ray-cast along the sensor's ``+z``."""

    def height_field(
        self, T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray, z_max_m: float = np.inf
    ) -> np.ndarray:
        """Lowest surface ``z`` (sensor frame, m) on each vertical line; ``1e9`` if none.

        Lines whose smooth-surface height exceeds ``z_max_m`` skip the texture solve.
        """
        ...


def _ray_frame(T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray):
    """Rays ``o + s d`` in the object frame, ``s`` = sensor z. Returns ``(o (N,3), d (3,))``."""
    R, t = T_sensor_obj.rotation, T_sensor_obj.translation
    p = np.stack([x_m.ravel() - t[0], y_m.ravel() - t[1], np.full(x_m.size, -t[2])], axis=1)
    return p @ R, R[2].copy()  # R^T (p - t) and R^T e_z


def _slab(o: np.ndarray, d: float, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Interval of ``s`` with ``|o + s d| <= half``."""
    if abs(d) < _EPS:
        inside = np.abs(o) <= half
        return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
    s1, s2 = (-half - o) / d, (half - o) / d
    return np.minimum(s1, s2), np.maximum(s1, s2)


def _disc(ox, oy, dx, dy, rho):
    """Interval of ``s`` with ``(ox + s dx)^2 + (oy + s dy)^2 <= rho^2``."""
    a = dx * dx + dy * dy
    c = ox * ox + oy * oy - rho * rho
    if a < _EPS:
        inside = c <= 0.0
        return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
    b = ox * dx + oy * dy
    disc = b * b - a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    lo = np.where(disc >= 0.0, (-b - sq) / a, np.inf)
    hi = np.where(disc >= 0.0, (-b + sq) / a, -np.inf)
    return lo, hi


@dataclass(frozen=True)
class CylinderShape:
    """Solid cylinder, axis along the object's local ``z``, centred at the origin.

    The texture, if any, is on the lateral surface (``u = r θ``, ``v = z``).
    """

    radius_m: float
    height_m: float
    texture: Texture | None = None
    texture_iters: int = field(default=3, repr=False)

    def __post_init__(self) -> None:
        _require_positive(radius_m=self.radius_m, height_m=self.height_m)

    def height_field(
        self, T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray, z_max_m: float = np.inf
    ) -> np.ndarray:
        o, d = _ray_frame(T_sensor_obj, x_m, y_m)
        r = self.radius_m
        cap_lo, cap_hi = _slab(o[:, 2], d[2], 0.5 * self.height_m)
        side_lo, side_hi = _disc(o[:, 0], o[:, 1], d[0], d[1], r)
        s_in = np.maximum(cap_lo, side_lo)
        s_out = np.minimum(cap_hi, side_hi)
        h = np.where(s_in <= s_out, s_in, _BIG)
        if self.texture is not None:
            # Side hits near the gel: solve for the displaced radius r - relief(θ, z).
            idx = np.nonzero((side_lo >= cap_lo) & (h < z_max_m))[0]
            if idx.size:
                oi = o[idx]
                s = h[idx]
                circ = 2.0 * np.pi * r
                for _ in range(self.texture_iters):
                    p = oi + s[:, None] * d
                    u = r * np.arctan2(p[:, 1], p[:, 0])
                    rho = r - self.texture.relief_m(u, p[:, 2], circ)
                    lo, hi = _disc(oi[:, 0], oi[:, 1], d[0], d[1], rho)
                    s = np.maximum(lo, cap_lo[idx])
                    s = np.where(s <= np.minimum(hi, cap_hi[idx]), s, _BIG)
                h[idx] = s
        return h.reshape(x_m.shape)


@dataclass(frozen=True)
class BoxShape:
    """Solid box of edge lengths ``size_m = (sx, sy, sz)``, centred at the origin.

    Its edges and corners make in-plane motion observable when they lie on the pad; the
    texture, if any, is on every face (face coordinates = the two tangent local axes).
    """

    size_m: tuple[float, float, float]
    texture: Texture | None = None
    texture_iters: int = field(default=3, repr=False)

    def __post_init__(self) -> None:
        if len(self.size_m) != 3:
            raise ValueError(f"BoxShape.size_m needs 3 edge lengths, got {self.size_m!r}")
        _require_positive(sx=self.size_m[0], sy=self.size_m[1], sz=self.size_m[2])
        if isinstance(self.texture, HelicalFlutes):
            raise ValueError("HelicalFlutes applies to a CylinderShape only")

    def height_field(
        self, T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray, z_max_m: float = np.inf
    ) -> np.ndarray:
        o, d = _ray_frame(T_sensor_obj, x_m, y_m)
        los, his = zip(*(_slab(o[:, i], d[i], 0.5 * self.size_m[i]) for i in range(3)), strict=True)
        lo = np.stack(los, axis=1)
        s_in = lo.max(axis=1)
        s_out = np.minimum(np.minimum(his[0], his[1]), his[2])
        h = np.where(s_in <= s_out, s_in, _BIG)
        if self.texture is not None:
            face = lo.argmax(axis=1)
            for k in range(3):
                dk = abs(d[k])
                idx = np.nonzero((face == k) & (h < z_max_m))[0]
                if idx.size == 0 or dk < 1e-3:
                    continue
                iu, iv = [i for i in range(3) if i != k]
                s0 = h[idx]
                s = s0
                for _ in range(self.texture_iters):
                    p = o[idx] + s[:, None] * d
                    s = s0 + self.texture.relief_m(p[:, iu], p[:, iv], None) / dk
                h[idx] = s
        return h.reshape(x_m.shape)


# ---- rendering --------------------------------------------------------------------------
@dataclass(frozen=True)
class TactileFrame:
    """One GelSight frame, as the real pipeline delivers it.

    Attributes:
        normal: ``(H, W, 3)`` unit normals of the deformed gel (``z`` out of the gel).
        depth: ``(H, W)`` gel indentation in metres (>= 0 in contact).
        mask: ``(H, W)`` bool contact mask.
        t_s: capture time in seconds, if known.
    """

    normal: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    t_s: float | None = None


def render(
    shape: Shape,
    T_sensor_obj: SE3,
    *,
    indentation_m: float,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
    depth_noise_std_m: float | None = None,
    blur_sigma_px: float = 1.5,
    mask_threshold_m: float = 1e-5,
    t_s: float | None = None,
    spec: GelSightSpec = GELSIGHT_MINI,
) -> TactileFrame:
    """Render the frame the sensor sees with the object at ``T_sensor_obj``.

    Args:
        shape: the held object's geometry (:class:`CylinderShape`, :class:`BoxShape`).
        T_sensor_obj: object pose in the sensor frame, as the physics engine gives it
            (surface touching ``z = 0`` when in contact).
        indentation_m: how far the object is pushed into the gel (0.3-1 mm at 70 N).
        noise_std: std of the Gaussian noise added to each normal component
            (the normals are renormalised).
        rng: random generator for the noise (default: ``np.random.default_rng()``).
        depth_noise_std_m: std of the depth noise; default ``noise_std * 1e-4`` m.
        blur_sigma_px: gel elasticity blur (pixels); 0 disables it.
        mask_threshold_m: contact where the depth exceeds this.
        t_s: capture time stored in the frame.
        spec: sensor geometry.

    Raises:
        ValueError: on a non-finite or negative parameter or a non-SE3 pose.
    """
    if not isinstance(T_sensor_obj, SE3):
        raise ValueError(f"T_sensor_obj must be an SE3, got {type(T_sensor_obj).__name__}")
    _require_nonneg(
        indentation_m=indentation_m,
        noise_std=noise_std,
        blur_sigma_px=blur_sigma_px,
        mask_threshold_m=mask_threshold_m,
    )
    if not np.all(np.isfinite(T_sensor_obj.matrix())):
        raise ValueError("T_sensor_obj has non-finite entries")
    X, Y = spec.pixel_grid_m()
    h = shape.height_field(T_sensor_obj, X, Y, z_max_m=indentation_m)
    pen = np.maximum(indentation_m - h, 0.0)
    depth = gaussian_filter(pen, blur_sigma_px, mode="nearest") if blur_sigma_px > 0 else pen
    s_m = spec.mm_per_pixel * 1e-3
    gy, gx = np.gradient(depth, s_m)
    normal = np.stack([gx, gy, np.ones_like(gx)], axis=-1)
    if noise_std > 0.0:
        rng = np.random.default_rng() if rng is None else rng
        sd = noise_std * 1e-4 if depth_noise_std_m is None else depth_noise_std_m
        normal += noise_std * rng.standard_normal(normal.shape, dtype=np.float32)
        depth = depth + sd * rng.standard_normal(depth.shape, dtype=np.float32)
    normal /= np.sqrt(np.einsum("hwc,hwc->hw", normal, normal))[..., None]
    return TactileFrame(normal=normal, depth=depth, mask=depth > mask_threshold_m, t_s=t_s)


# ---- ground truth -----------------------------------------------------------------------
def contact_motion(
    T_sensor_obj_ref: SE3,
    T_sensor_obj_cur: SE3,
    indentation_ref_m: float,
    indentation_cur_m: float | None = None,
) -> SE3:
    """Rigid motion ``T_ref_cur`` of the contact geometry between two rendered frames.

    The sensor sees the object moved by ``S(d) = T_z(-d)``, so the motion of what it sees,
    in the sensor frame, is ``S(d_cur) T_cur T_ref^-1 S(d_ref)^-1``; this is what
    :class:`NormalFlowTracker` estimates. (On a real sensor the indentation is part of the
    object's true pose and the estimate is the object's motion directly.)
    """
    d_cur = indentation_ref_m if indentation_cur_m is None else indentation_cur_m
    S_ref = SE3.from_translation([0.0, 0.0, -indentation_ref_m])
    S_cur = SE3.from_translation([0.0, 0.0, -d_cur])
    return S_cur @ T_sensor_obj_cur @ T_sensor_obj_ref.inverse() @ S_ref.inverse()


def object_motion_from_contact(T_ref_cur: SE3, indentation_m: float) -> SE3:
    """Inverse of :func:`contact_motion` at constant indentation.

    Returns ``D`` with ``T_sensor_obj_cur = D @ T_sensor_obj_ref`` (simulator poses).
    """
    S = SE3.from_translation([0.0, 0.0, -indentation_m])
    return S.inverse() @ T_ref_cur @ S


def _require_positive(**values: float) -> None:
    for name, v in values.items():
        if not np.isfinite(v) or v <= 0.0:
            raise ValueError(f"{name} must be a finite positive number, got {v!r}")


def _require_nonneg(**values: float) -> None:
    for name, v in values.items():
        if not np.isfinite(v) or v < 0.0:
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
