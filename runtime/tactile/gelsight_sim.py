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
   (renormalised) and on the depth, drawn by :func:`standard_normal_f32`.

Steps 1-4 are computed on the contact region only (the footprint of the solid below
``z = indentation_m``, see :func:`_contact_depth`), which gives the full-image result: the
gel is flat elsewhere. The texture's fixed-point iteration only runs on the lines that
meet relief.

The contact geometry seen by the sensor is therefore the object moved by
``S = T_z(-indentation_m)``. :func:`contact_motion` gives the rigid motion of that
geometry between two object poses (the ground truth of
:class:`costream_runtime.tactile.normalflow.NormalFlowTracker`), and
:func:`object_motion_from_contact` maps an estimate back to a change of ``T_sensor_obj``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from typing import Protocol

import numpy as np
from scipy.ndimage import correlate1d
from scipy.special import ndtri

from costream_plan.se3 import SE3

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
    "standard_normal_f32",
]

_BIG = 1e9  # "no hit" height (m)
_EPS = 1e-12
_BLUR_TRUNCATE = 4.0  # gel blur kernel radius, in sigmas (scipy's default truncation)
_FOOTPRINT_TILTS = 96  # tilt angles sampled by the contact-footprint bound
_NORMAL_DTYPE = np.float32  # the normal map (the real pipeline outputs float32 too)
_ROWS_PER_BLOCK = 64  # full-image passes run on blocks of rows (~0.5 MB of normals)


@dataclass(frozen=True)
class GelSightSpec:
    """Sensor geometry (image size in pixels, pixel pitch, frame rate) and the gel.

    The gel window is the image: ``width_px x height_px`` at ``mm_per_pixel`` (20.3 x
    15.2 mm for the Mini's calibration). The gel is modelled as a Winkler foundation
    (independent springs): a pixel of area ``a`` pressed ``p`` deep carries
    ``gel_stiffness_n_per_m3 · a · p``, so a grip force ``F`` sets the indentation ``d``
    by ``F = k a Σ max(0, d - h)`` over the object's height field ``h`` — a flat face
    spreads the force and sinks less than a thin rod. ``k`` is chosen so that the
    project's reference figure holds: an 8 mm rod across the window sinks 0.8 mm under
    a 60 N grasp (the runtime's former fixed indentation). The indentation is capped at
    ``max_indentation_m`` (the gel bottoms out).
    """

    width_px: int = 320
    height_px: int = 240
    mm_per_pixel: float = 0.0634
    rate_hz: float = 25.0
    gel_stiffness_n_per_m3: float = 1.1e9
    max_indentation_m: float = 1.5e-3

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(H, W)``."""
        return (self.height_px, self.width_px)

    def pixel_axes_m(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x_m (W,), y_m (H,))``: pixel-centre coordinates of the columns and of the rows."""
        return _pixel_axes(self.width_px, self.height_px, self.mm_per_pixel)

    def pixel_grid_m(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x_m, y_m)`` of every pixel, each of shape ``(H, W)`` (read-only, cached)."""
        return _pixel_grid(self.width_px, self.height_px, self.mm_per_pixel)


GELSIGHT_MINI = GelSightSpec()


@cache
def _pixel_axes(w: int, h: int, mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    s = mm_per_px * 1e-3
    x = (np.arange(w) - (w - 1) / 2.0) * s
    y = (np.arange(h) - (h - 1) / 2.0) * s
    x.flags.writeable = False
    y.flags.writeable = False
    return x, y


@cache
def _pixel_grid(w: int, h: int, mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    X, Y = np.meshgrid(*_pixel_axes(w, h, mm_per_px))
    X.flags.writeable = False
    Y.flags.writeable = False
    return X, Y


# ---- textures ---------------------------------------------------------------------------
class Texture(Protocol):
    """Surface relief: depth (m, >= 0, into the material) at surface coordinates.

    ``u_m, v_m`` are surface coordinates in metres: on a cylinder ``u = r θ`` (arc length,
    ``θ = atan2(y, x)`` in the object frame) and ``v = z``; on a box face the two local
    coordinates tangent to the face. ``circumference_m`` is ``2 π r`` on a cylinder and
    ``None`` on a flat face. The inputs are left untouched. The relief only removes
    material, which the renderer relies on (it bounds the contact by the untextured
    solid).
    """

    def relief_m(
        self, u_m: np.ndarray, v_m: np.ndarray, circumference_m: float | None
    ) -> np.ndarray: ...


def _cos_f32(x: np.ndarray) -> np.ndarray:
    """``cos(x)`` for ``x`` in ``[0, π]``, evaluated in float32, returned in ``x``'s dtype.

    numpy vectorises the float32 cosine (about 20x faster than the float64 one here); the
    absolute error is below 2e-7, i.e. below 0.05 nm of a 0.25 mm relief. At ``x = π``
    it is exactly -1.
    """
    return np.cos(x.astype(np.float32)).astype(x.dtype)


def _groove(phase: np.ndarray, width_frac: float, depth_m: float) -> np.ndarray:
    """Raised-cosine grooves of a periodic phase (period 1), ``depth_m`` deep.

    ``a`` is the distance to the nearest groove centre in groove half-widths; the relief
    is ``depth_m (1 + cos(π a)) / 2`` for ``a < 1`` and exactly 0 beyond (``π a`` is
    clamped to ``π``). ``phase`` is overwritten.
    """
    a = np.subtract(phase, np.rint(phase), out=phase)  # in [-1/2, 1/2]
    np.abs(a, out=a)
    a *= 2.0 * np.pi / width_frac
    np.minimum(a, np.pi, out=a)
    g = _cos_f32(a)
    g *= 0.5 * depth_m
    g += 0.5 * depth_m
    return g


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
        phase = u_m * float(self.n_starts / circumference_m)
        phase -= v_m * float(self.n_starts / self.lead_m)
        relief = _groove(phase, self.width_frac, self.depth_m)
        if self.runout_z_m is not None:
            # Depth ramp (1 - cos(π a)) / 2 over the run-out, a in [0, 1].
            a = np.subtract(v_m, self.runout_z_m)
            a *= float(np.pi / self.runout_len_m)
            np.clip(a, 0.0, np.pi, out=a)
            ramp = _cos_f32(a)
            ramp *= -0.5
            ramp += 0.5
            relief *= ramp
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
        ku = float(np.cos(a) / self.pitch_m)
        if circumference_m is not None:
            ku = max(1.0, round(circumference_m * ku)) / circumference_m
        kv = float(np.sin(a) / self.pitch_m)
        pu, pv = u_m * ku, v_m * kv
        return np.maximum(
            _groove(pu + pv, self.width_frac, self.depth_m),
            _groove(pu - pv, self.width_frac, self.depth_m),
        )


# ---- shapes -----------------------------------------------------------------------------
class Shape(Protocol):
    """Convex object geometry that can be ray-cast along the sensor's ``+z``."""

    def support_m(
        self,
        T_sensor_obj: SE3,
        dirs: np.ndarray,
        xy_box_m: tuple[float, float, float, float] | None = None,
    ) -> np.ndarray:
        """Support function of the untextured solid in the sensor frame.

        For each row ``g`` of ``dirs`` ``(n, 3)``: ``max g · q`` over the solid's points
        ``q``, or only over those above the box ``xy_box_m = (x_lo, x_hi, y_lo, y_hi)``
        (an upper bound is enough; ``-inf`` if no point is there). The renderer bounds the
        contact patch with it.
        """
        ...

    def height_field(
        self, T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray, z_max_m: float = np.inf
    ) -> np.ndarray:
        """Lowest surface ``z`` (sensor frame, m) on each vertical line; ``1e9`` if none.

        ``x_m`` and ``y_m`` broadcast against each other (full grids, or a row of ``x``
        and a column of ``y``); the result has their broadcast shape. Lines whose
        smooth-surface height exceeds ``z_max_m`` skip the texture solve.
        """
        ...


def _ray_dir(T_sensor_obj: SE3) -> tuple[float, float, float]:
    """Direction ``d = R^T e_z`` of the vertical rays ``o + s d`` in the object frame."""
    return tuple(float(v) for v in T_sensor_obj.rotation[2])


def _ray_coords(T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray, vecs) -> list:
    """Coordinates of the vertical rays' origins in the object frame (``s`` = sensor z).

    For each object-frame vector ``v`` of ``vecs``: ``v · o`` with ``o = R^T (p - t)``,
    ``p = (x, y, 0)``, of the broadcast shape of ``x_m, y_m``. It is affine in ``(x, y)``,
    so with a row of ``x`` and a column of ``y`` each costs a single full-size add.
    """
    R, t = T_sensor_obj.rotation, T_sensor_obj.translation
    dx = np.asarray(x_m) - t[0]
    dy = np.asarray(y_m) - t[1]
    return [
        np.add(dx * cx, dy * cy - t[2] * cz)
        for cx, cy, cz in (R @ np.asarray(v, dtype=float) for v in vecs)
    ]


def _slab(o: np.ndarray, d: float, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Interval of ``s`` with ``|o + s d| <= half``."""
    if abs(d) < _EPS:
        inside = np.abs(o) <= half
        return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
    near, far = (-half, half) if d > 0.0 else (half, -half)
    lo = near - o
    lo /= d
    hi = far - o
    hi /= d
    return lo, hi


def _disc(s_c: np.ndarray, dist2: np.ndarray, inv_a: float | None, rho: float | np.ndarray):
    """Interval of ``s`` where the ray ``o + s d`` is within ``rho`` of the object's ``z`` axis.

    ``s_c`` is the ray parameter of the closest approach to the axis, ``dist2`` its squared
    distance and ``inv_a = 1 / |d_xy|²`` (None for rays parallel to the axis, which are
    inside everywhere or nowhere): ``|s - s_c| <= sqrt((rho² - dist2) inv_a)``. Returns
    ``(lo, hi, miss)``; ``lo, hi`` are meaningful only where not ``miss``. An array
    ``rho`` is overwritten.
    """
    if isinstance(rho, np.ndarray):
        half = np.multiply(rho, rho, out=rho)
        half -= dist2
    else:
        half = rho * rho - dist2
    miss = half < 0.0
    if inv_a is None:
        return np.full_like(half, -np.inf), np.full_like(half, np.inf), miss
    np.sqrt(np.maximum(half, 0.0, out=half), out=half)
    half *= np.sqrt(inv_a)
    return s_c - half, np.add(s_c, half, out=half), miss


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

    def support_m(
        self,
        T_sensor_obj: SE3,
        dirs: np.ndarray,
        xy_box_m: tuple[float, float, float, float] | None = None,
    ) -> np.ndarray:
        """Support function: an axis segment plus a disc of radius ``r`` ⟂ to it.

        ``h(g) = g · c + l |g · A| + r |g - (g · A) A|`` (centre ``c``, half-length ``l``,
        axis ``A``). With a box, the segment is first trimmed to the stations ``w`` whose
        cross-section disc overlaps the box in ``x`` and in ``y`` (disc centre
        ``± r sqrt(1 - A_k²)``), so a long bit crossing the pad is bounded by its part over
        the pad.
        """
        R, t = T_sensor_obj.rotation, T_sensor_obj.translation
        A = R[:, 2]
        w_lo, w_hi = -0.5 * self.height_m, 0.5 * self.height_m
        if xy_box_m is not None:
            for k, (b_lo, b_hi) in enumerate((xy_box_m[:2], xy_box_m[2:])):
                reach = self.radius_m * np.sqrt(max(1.0 - A[k] * A[k], 0.0))
                lo, hi = b_lo - reach - t[k], b_hi + reach - t[k]  # range of w A_k
                if abs(A[k]) < _EPS:
                    if not lo <= 0.0 <= hi:
                        return np.full(len(dirs), -np.inf)
                    continue
                w1, w2 = sorted((lo / A[k], hi / A[k]))
                w_lo, w_hi = max(w_lo, w1), min(w_hi, w2)
            if w_lo > w_hi:
                return np.full(len(dirs), -np.inf)
        g = dirs @ R  # directions in the object frame
        return (
            dirs @ (t + 0.5 * (w_lo + w_hi) * A)
            + 0.5 * (w_hi - w_lo) * np.abs(g[:, 2])
            + self.radius_m * np.hypot(g[:, 0], g[:, 1])
        )

    def height_field(
        self, T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray, z_max_m: float = np.inf
    ) -> np.ndarray:
        d = _ray_dir(T_sensor_obj)
        a = d[0] * d[0] + d[1] * d[1]
        axes = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
        if a >= _EPS:  # closest approach to the axis: s_c = -(o · d) / a, w = o × d
            axes += [(-d[0] / a, -d[1] / a, 0.0), (d[1], -d[0], 0.0)]
        ox, oy, oz, *approach = _ray_coords(T_sensor_obj, x_m, y_m, axes)
        if approach:
            s_c, dist2 = approach
            dist2 *= dist2
            dist2 *= 1.0 / a
            inv_a = 1.0 / a
        else:  # rays parallel to the axis
            s_c, dist2, inv_a = np.zeros_like(ox), ox * ox + oy * oy, None
        cap_lo, cap_hi = _slab(oz, d[2], 0.5 * self.height_m)
        side_lo, side_hi, miss = _disc(s_c, dist2, inv_a, self.radius_m)
        side = side_lo >= cap_lo  # the entry point is on the lateral surface
        h = np.maximum(cap_lo, side_lo, out=side_lo)
        miss |= h > np.minimum(cap_hi, side_hi, out=side_hi)
        np.copyto(h, _BIG, where=miss)
        if self.texture is not None and self.texture_iters > 0:
            # Side hits near the gel: solve for the displaced radius r - relief(θ, z).
            side &= h < z_max_m
            idx = np.flatnonzero(side)
            o = [v.ravel() for v in (ox, oy, oz)]
            relief = self._relief_at([v.take(idx) for v in o], d, h.ravel().take(idx))
            # A line without relief at its smooth hit re-finds that hit: a fixed point.
            has_relief = relief > 0.0
            live = idx[has_relief]
            if live.size:
                rays = [v.ravel().take(live) for v in (*o, s_c, dist2, cap_lo, cap_hi)]
                h.ravel()[live] = self._textured_hits(rays, d, inv_a, relief[has_relief])
        return h

    def _relief_at(self, o: list[np.ndarray], d, s: np.ndarray) -> np.ndarray:
        """Texture relief at the points ``o + s d`` (``o = [ox, oy, oz]``, object frame)."""
        px, py, pz = (np.multiply(s, d_k) for d_k in d)
        px += o[0]
        py += o[1]
        pz += o[2]
        u = np.arctan2(py, px, out=px)
        u *= self.radius_m
        return self.texture.relief_m(u, pz, 2.0 * np.pi * self.radius_m)

    def _textured_hits(
        self, rays: list[np.ndarray], d, inv_a: float | None, relief: np.ndarray
    ) -> np.ndarray:
        """Fixed-point solve of the hits on the displaced surface ``r - relief(θ, z)``.

        ``rays = [ox, oy, oz, s_c, dist2, cap_lo, cap_hi]`` of the lines to solve (see
        :func:`_disc`), ``relief`` the relief at their smooth-surface hits. Each iteration
        intersects the ray with the circle of the displaced radius, clipped by the caps (a
        miss gives ``1e9``), and evaluates the relief at the new hit for the next one.
        """
        ox, oy, oz, s_c, dist2, cap_lo, cap_hi = rays
        for it in range(self.texture_iters):
            rho = np.subtract(self.radius_m, relief, out=relief)
            lo, hi, miss = _disc(s_c, dist2, inv_a, rho)
            s = np.maximum(lo, cap_lo, out=lo)
            miss |= s > np.minimum(hi, cap_hi, out=hi)
            np.copyto(s, _BIG, where=miss)
            if it + 1 < self.texture_iters:
                relief = self._relief_at([ox, oy, oz], d, s)
        return s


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

    def support_m(
        self,
        T_sensor_obj: SE3,
        dirs: np.ndarray,
        xy_box_m: tuple[float, float, float, float] | None = None,
    ) -> np.ndarray:
        """Support function ``g · t + Σ_i (size_i / 2) |g · axis_i|`` (ignores the box)."""
        half = 0.5 * np.asarray(self.size_m, dtype=float)
        return dirs @ T_sensor_obj.translation + np.abs(dirs @ T_sensor_obj.rotation) @ half

    def height_field(
        self, T_sensor_obj: SE3, x_m: np.ndarray, y_m: np.ndarray, z_max_m: float = np.inf
    ) -> np.ndarray:
        d = _ray_dir(T_sensor_obj)
        o = _ray_coords(T_sensor_obj, x_m, y_m, np.eye(3))
        los, his = zip(*(_slab(o[i], d[i], 0.5 * self.size_m[i]) for i in range(3)), strict=True)
        lo = np.stack(los)
        s_in = lo.max(axis=0)
        s_out = np.minimum(np.minimum(his[0], his[1]), his[2])
        h = np.where(s_in <= s_out, s_in, _BIG)
        if self.texture is not None:
            face = lo.argmax(axis=0)
            for k in range(3):
                dk = abs(d[k])
                idx = np.flatnonzero((face == k) & (h < z_max_m))
                if idx.size == 0 or dk < 1e-3:
                    continue
                iu, iv = [i for i in range(3) if i != k]
                ou, ov = o[iu].ravel().take(idx), o[iv].ravel().take(idx)
                s0 = h.ravel().take(idx)
                s = s0
                for _ in range(self.texture_iters):
                    s = s0 + self.texture.relief_m(ou + s * d[iu], ov + s * d[iv], None) / dk
                h.ravel()[idx] = s
        return h


# ---- rendering --------------------------------------------------------------------------
@dataclass(frozen=True)
class TactileFrame:
    """One GelSight frame, as the real pipeline delivers it.

    Attributes:
        normal: ``(H, W, 3)`` unit normals of the deformed gel (``z`` out of the gel),
            float32 (as the real pipeline's; half the memory traffic of float64).
        depth: ``(H, W)`` gel indentation in metres (>= 0 in contact).
        mask: ``(H, W)`` bool contact mask.
        t_s: capture time in seconds, if known.
        indentation_m: how far the object was pushed into the gel (0 without contact;
            ground truth, for :func:`contact_motion`).
    """

    normal: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    t_s: float | None = None
    indentation_m: float = 0.0


@cache
def _tilted_directions(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Directions ``cos β e - sin β e_z`` for ``e = +x, -x, +y, -y`` (in that order) and
    ``β_j = j π / 2n``, ``j < n``, then ``-e_z``: ``(4 n + 1, 3)``; also ``cos β`` and
    ``sin β`` ``(n,)``."""
    beta = np.arange(n) * (0.5 * np.pi / n)
    c, s = np.cos(beta), np.sin(beta)
    dirs = np.zeros((4, n, 3))
    for i, (axis, sign) in enumerate(((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0))):
        dirs[i, :, axis] = sign * c
        dirs[i, :, 2] = -s
    dirs = np.vstack([dirs.reshape(-1, 3), [0.0, 0.0, -1.0]])
    for a in (dirs, c, s):
        a.flags.writeable = False
    return dirs, c, s


def _footprint_xy(
    shape: Shape, T_sensor_obj: SE3, z_max_m: float, xy_box_m: tuple[float, float, float, float]
) -> tuple[float, float, float, float] | None:
    """Box ``(x_lo, x_hi, y_lo, y_hi)`` (m) holding every vertical line over ``xy_box_m``
    that meets the solid below ``z = z_max_m``; None if there is none.

    Only these lines can have penetration (the texture only removes material). For the
    convex solid ``K`` (its part over the box) and a horizontal direction ``e``, Lagrangian
    duality bounds the extent of ``K ∩ {z <= c}``: ``max e · q <= h_K(e - λ e_z) + λ c``
    for every ``λ >= 0``, with equality at the best ``λ``. With ``λ = tan β`` and ``h_K``
    positively homogeneous, each sampled tilt ``β ∈ [0, π/2)`` gives the bound
    ``(h_K(cos β e - sin β e_z) + c sin β) / cos β``; their minimum is conservative and,
    with 96 tilts, close to the exact extent.
    """
    dirs, cos_b, sin_b = _tilted_directions(_FOOTPRINT_TILTS)
    h = shape.support_m(T_sensor_obj, dirs, xy_box_m)
    if not -h[-1] < z_max_m:  # the lowest point is above the plane
        return None
    bounds = (h[:-1].reshape(4, -1) + z_max_m * sin_b) / cos_b
    x_hi, neg_x_lo, y_hi, neg_y_lo = bounds.min(axis=1)
    return -neg_x_lo, x_hi, -neg_y_lo, y_hi


def _pixel_span(lo_m: float, hi_m: float, n: int, s_m: float) -> tuple[int, int]:
    """Half-open index range of the pixels ``i`` (at ``(i - (n-1)/2) s``) in ``[lo_m, hi_m]``
    (widened by a pixel each side, clipped to ``[0, n)``)."""
    c = (n - 1) / 2.0
    i0 = np.floor(np.clip(lo_m / s_m + c, -1.0, n))
    i1 = np.ceil(np.clip(hi_m / s_m + c, -1.0, n)) + 1
    return int(max(i0, 0)), int(min(i1, n))


def _grow(lo: int, hi: int, margin: int, n: int) -> tuple[int, int]:
    """``[lo, hi)`` grown by ``margin`` each side, clipped to ``[0, n)``."""
    return max(lo - margin, 0), min(hi + margin, n)


def render(
    shape: Shape,
    T_sensor_obj: SE3,
    *,
    indentation_m: float | None = None,
    grip_force_n: float | None = None,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
    depth_noise_std_m: float | None = None,
    blur_sigma_px: float = 1.5,
    mask_threshold_m: float = 1e-5,
    t_s: float | None = None,
    spec: GelSightSpec = GELSIGHT_MINI,
) -> TactileFrame:
    """Render the frame the sensor sees with the object at ``T_sensor_obj``.

    Only the contact region is computed (see :func:`_contact_depth`); elsewhere the gel
    is flat: depth 0, normal ``(0, 0, 1)`` (plus the noise, drawn over the whole image).

    Args:
        shape: the held object's geometry (:class:`CylinderShape`, :class:`BoxShape`).
        T_sensor_obj: object pose in the sensor frame, as the physics engine gives it
            (surface touching ``z = 0`` when in contact).
        indentation_m: how far the object is pushed into the gel (0.3-1 mm at 70 N), a
            signed offset along the pad normal (see :func:`contact_motion`).
        grip_force_n: instead of ``indentation_m``: the force pressing the object onto
            the gel; the indentation follows from the gel model (see
            :class:`GelSightSpec`) and the object's geometry under the pad.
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
    if (indentation_m is None) == (grip_force_n is None):
        raise ValueError("give exactly one of indentation_m and grip_force_n")
    # The indentation is a signed offset along the pad normal: negative where the physics
    # already holds the object's surface below the pad's plane (a soft contact) by more
    # than the gel model would push it in (a force-solved indentation comes out so).
    if indentation_m is not None and not math.isfinite(indentation_m):
        raise ValueError(f"indentation_m must be a finite number, got {indentation_m!r}")
    _require_nonneg(
        **({} if grip_force_n is None else {"grip_force_n": grip_force_n}),
        noise_std=noise_std,
        blur_sigma_px=blur_sigma_px,
        mask_threshold_m=mask_threshold_m,
    )
    if not np.all(np.isfinite(T_sensor_obj.matrix())):
        raise ValueError("T_sensor_obj has non-finite entries")
    depth = np.zeros(spec.shape)
    normal = np.zeros((*spec.shape, 3), dtype=_NORMAL_DTYPE)
    normal[..., 2] = 1.0
    contact = _contact_depth(shape, T_sensor_obj, indentation_m, blur_sigma_px, spec, grip_force_n)
    used_m = 0.0
    if contact is not None:
        window, depth_win, used_m = contact
        depth[window] = depth_win
        # 4. Gel normals from the central differences of the depth (metres).
        gy, gx = np.gradient(depth_win, spec.mm_per_pixel * 1e-3)
        n_win = normal[window]
        if noise_std > 0.0:
            n_win[..., 0], n_win[..., 1] = gx, gy  # normalised below, with the noise
        else:
            _unit_normals(gx, gy, out=n_win)
    # 5. Noise (normals renormalised), contact mask.
    if noise_std > 0.0:
        rng = np.random.default_rng() if rng is None else rng
        sd = noise_std * 1e-4 if depth_noise_std_m is None else depth_noise_std_m
        draws = standard_normal_f32(rng, normal.size + depth.size)
        noise = draws[: normal.size].reshape(normal.shape)
        noise *= noise_std
        depth_noise = draws[normal.size :].reshape(depth.shape)
        depth_noise *= sd
        depth += depth_noise
        for r in range(0, normal.shape[0], _ROWS_PER_BLOCK):  # block by block, in cache
            block = normal[r : r + _ROWS_PER_BLOCK]
            block += noise[r : r + _ROWS_PER_BLOCK]
            _normalize(block)
    return TactileFrame(
        normal=normal, depth=depth, mask=depth > mask_threshold_m, t_s=t_s, indentation_m=used_m
    )


def _contact_depth(
    shape: Shape,
    T_sensor_obj: SE3,
    indentation_m: float | None,
    blur_sigma_px: float,
    spec: GelSightSpec,
    grip_force_n: float | None = None,
) -> tuple[tuple[slice, slice], np.ndarray, float] | None:
    """Steps 1-3 of the model on the contact window: ``(window, depth, indentation_m)``,
    or None when nothing over the pad reaches into the gel. The depth is exactly 0
    outside the window. With ``grip_force_n`` the indentation is solved from the gel
    model on the height field cast to the gel's ``max_indentation_m``.

    The height field is ray-cast on the footprint box of the solid below
    ``z = indentation_m`` (:func:`_footprint_xy`): no other line can have penetration.
    The blur runs on the box of the pixels with penetration grown by the blur radius plus
    two pixels. Outside that window the penetration, the blurred depth and its central
    differences vanish; inside, the result is the full-image one, because the window's
    inner borders hold zeros, which the blur's ``nearest`` extension and
    ``np.gradient``'s one-sided edge differences reproduce.
    """
    H, W = spec.shape
    x, y = spec.pixel_axes_m()
    s_m = spec.mm_per_pixel * 1e-3
    z_cast = spec.max_indentation_m if grip_force_n is not None else indentation_m
    fp = _footprint_xy(shape, T_sensor_obj, z_cast, (x[0], x[-1], y[0], y[-1]))
    if fp is None:
        return None
    (c0, c1), (r0, r1) = _pixel_span(fp[0], fp[1], W, s_m), _pixel_span(fp[2], fp[3], H, s_m)
    if c0 >= c1 or r0 >= r1:
        return None
    # 1-2. Height field on the footprint box, then the penetration.
    pen = shape.height_field(T_sensor_obj, x[None, c0:c1], y[r0:r1, None], z_cast)
    if grip_force_n is not None:
        indentation_m = _indentation_for_force(pen, grip_force_n, spec)
    np.subtract(indentation_m, pen, out=pen)
    np.maximum(pen, 0.0, out=pen)
    in_rows, in_cols = np.flatnonzero(pen.any(axis=1)), np.flatnonzero(pen.any(axis=0))
    if in_rows.size == 0:
        return None
    pen = pen[in_rows[0] : in_rows[-1] + 1, in_cols[0] : in_cols[-1] + 1]
    r0, c0 = r0 + in_rows[0], c0 + in_cols[0]
    # The window, and the penetration in it.
    radius = int(_BLUR_TRUNCATE * blur_sigma_px + 0.5)
    wr0, wr1 = _grow(r0, r0 + pen.shape[0], radius + 2, H)
    wc0, wc1 = _grow(c0, c0 + pen.shape[1], radius + 2, W)
    depth = np.zeros((wr1 - wr0, wc1 - wc0))
    depth[r0 - wr0 : r0 - wr0 + pen.shape[0], c0 - wc0 : c0 - wc0 + pen.shape[1]] = pen
    # 3. Gel elasticity blur, separable (scipy's gaussian_filter, mode "nearest"; a
    # one-tap kernel, radius 0, is the identity).
    if radius > 0:
        kernel = _blur_kernel(blur_sigma_px, radius)
        rows_blurred = correlate1d(depth, kernel, axis=0, mode="nearest")
        correlate1d(rows_blurred, kernel, axis=1, output=depth, mode="nearest")
    return (slice(wr0, wr1), slice(wc0, wc1)), depth, float(indentation_m)


def _indentation_for_force(h: np.ndarray, force_n: float, spec: GelSightSpec) -> float:
    """Indentation ``d`` with ``force_n = k a Σ max(0, d - h_i)`` (Winkler gel, see
    :class:`GelSightSpec`), capped at ``spec.max_indentation_m``.

    ``F(d)`` is piecewise linear and increasing: with the heights sorted, on the piece
    where the ``j`` lowest lines touch, ``F = k a (j d - Σ_{i<j} h_i)``.
    """
    cap = spec.max_indentation_m
    hs = np.sort(h[h < cap], axis=None)
    if hs.size == 0:
        return cap
    c = force_n / (spec.gel_stiffness_n_per_m3 * (spec.mm_per_pixel * 1e-3) ** 2)
    j = np.arange(1, hs.size + 1)
    d = (c + np.cumsum(hs)) / j  # the d of each piece, valid where h_{j-1} <= d <= h_j
    upper = np.append(hs[1:], np.inf)
    ok = np.flatnonzero(d <= upper)
    return float(min(d[ok[0]], cap)) if ok.size else cap


@cache
def _blur_kernel(sigma_px: float, radius: int) -> np.ndarray:
    """Normalised Gaussian taps ``-radius..radius`` (the kernel of scipy's gaussian_filter)."""
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (sigma_px * sigma_px) * x**2)
    phi /= phi.sum()
    phi.flags.writeable = False
    return phi


_QUANTILE_BITS = 16  # the Gaussian sampler's table: 2**16 quantiles


@cache
def _normal_quantiles() -> np.ndarray:
    """The ``2**16`` quantiles ``Φ⁻¹((i + 1/2) / 2**16)`` of the standard normal, float32."""
    n = 1 << _QUANTILE_BITS
    q = ndtri((np.arange(n) + 0.5) / n).astype(np.float32)
    q.flags.writeable = False
    return q


def standard_normal_f32(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` standard-normal draws (float32, a new writable array) from ``rng``.

    Inverse-CDF sampling from a table: each draw is the quantile of a uniform 16-bit
    index (four per 64-bit word of ``rng``'s bit generator), i.e. the normal distribution
    discretised to 65536 equiprobable values, whose tails end at ±4.17 σ (variance
    0.99998). For sensor noise this is indistinguishable from numpy's sampler and ~7x
    cheaper: a frame needs 307 200 draws (3 normal components and the depth of 76 800
    pixels), 0.5 ms instead of 3-4 ms. Deterministic for a seeded ``rng``.
    """
    if n <= 0:
        return np.zeros(max(n, 0), dtype=np.float32)
    words = rng.bit_generator.random_raw(-(-n // 4))
    idx = np.asarray(words, dtype=np.uint64).view(np.uint16)[:n]
    return _normal_quantiles().take(idx)


def _unit_normals(gx: np.ndarray, gy: np.ndarray, out: np.ndarray) -> None:
    """``out[..., :] = (gx, gy, 1) / |(gx, gy, 1)|``."""
    inv = gx * gx
    inv += gy * gy
    inv += 1.0
    np.sqrt(inv, out=inv)
    np.divide(1.0, inv, out=inv)
    np.multiply(gx, inv, out=out[..., 0])
    np.multiply(gy, inv, out=out[..., 1])
    out[..., 2] = inv


def _normalize(v: np.ndarray) -> None:
    """Scale the 3-vectors along the last axis of ``v`` to unit length, in place."""
    norm = np.square(v[..., 0])
    norm += np.square(v[..., 1])
    norm += np.square(v[..., 2])
    np.sqrt(norm, out=norm)
    v /= norm[..., None]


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
