"""Physical cavities (round bores, rectangular slots) cut into a box, as unions of boxes.

MuJoCo collides convex shapes only, so a hole is built from convex pieces. Everything is laid
out in the cavity's affordance frame ``A`` (origin at the mouth centre on the box face, z into
the cavity) over the box's extent in that frame, ``x ∈ [x_min, x_max]``, ``y ∈ [y_min, y_max]``,
``z ∈ [0, z_max]``:

* **bore** of radius ``r``, depth ``h`` and mouth chamfer ``c`` (45°): a ring of ``N`` boxes
  whose inner faces are the sides of a regular ``N``-gon with apothem ``r`` (the peg sees flat
  faces at distance ``r`` from the axis) for ``z ∈ [c, h]``; a second ring of apothem ``r + c``
  for ``z ∈ [0, c]``; a ring of ``N`` boxes tilted 45° whose inner faces are the chamfer cone
  from ``(ρ, z) = (r + c, 0)`` to ``(r, c)``; a square frame of four boxes around the rings;
  and the floor under the hole for ``z ∈ [h, z_max]`` (none when the hole goes through).
* **slot** of width ``w`` (along A's x), length ``l`` (along y), depth ``h`` and mouth chamfer
  ``c`` (45°): the frame of four boxes around the ``w × l`` rectangle for ``z ∈ [c, h]``, a
  second frame around the ``(w + 2c) × (l + 2c)`` mouth for ``z ∈ [0, c]``, four slabs tilted
  45° whose inner faces are the chamfer planes, and the floor under it.

Pieces overlap each other where convenient: they belong to one body and never collide with
each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from costream_plan.se3 import SE3

_EPS_M = 1e-9


@dataclass(frozen=True)
class BoxPiece:
    """A box ``half_size_m`` (3,) at pose ``T_A_box`` in the cavity frame."""

    half_size_m: np.ndarray
    T_A_box: SE3


@dataclass(frozen=True)
class Region:
    """Extent of the solid in the cavity frame A, m (the mouth face is z = 0)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_max: float


def _aabb(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> BoxPiece | None:
    if x1 - x0 <= _EPS_M or y1 - y0 <= _EPS_M or z1 - z0 <= _EPS_M:
        return None
    half = 0.5 * np.array([x1 - x0, y1 - y0, z1 - z0])
    return BoxPiece(half, SE3.from_translation([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2]))


def _rz(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def frame_pieces(
    sx: float, sy: float, region: Region, z0: float = 0.0, z1: float | None = None
) -> list[BoxPiece]:
    """Four boxes filling ``region`` outside the rectangle ``|x| < sx, |y| < sy`` for
    ``z ∈ [z0, z1]`` (default: from the mouth to the region's bottom)."""
    R = region
    z1 = region.z_max if z1 is None else z1
    pieces = [
        _aabb(R.x_min, -sx, R.y_min, R.y_max, z0, z1),
        _aabb(sx, R.x_max, R.y_min, R.y_max, z0, z1),
        _aabb(-sx, sx, R.y_min, -sy, z0, z1),
        _aabb(-sx, sx, sy, R.y_max, z0, z1),
    ]
    return [p for p in pieces if p is not None]


def _check_room(half_x: float, half_y: float, region: Region, what: str) -> None:
    room = min(-region.x_min - half_x, region.x_max - half_x, -region.y_min - half_y,
               region.y_max - half_y)  # fmt: skip
    if room < 1e-3:
        raise ValueError(
            f"{what} does not fit in its box: it needs ±{half_x:.4f} m x ±{half_y:.4f} m plus 1 mm "
            f"of wall around the mouth, the box spans x [{region.x_min:.4f}, {region.x_max:.4f}], "
            f"y [{region.y_min:.4f}, {region.y_max:.4f}] in the cavity frame"
        )


def _ring(r_in: float, thickness: float, z0: float, z1: float, n: int) -> list[BoxPiece]:
    half_w = (r_in + thickness) * np.tan(np.pi / n)
    out = []
    for k in range(n):
        th = 2 * np.pi * k / n
        rc = r_in + thickness / 2
        pos = [rc * np.cos(th), rc * np.sin(th), (z0 + z1) / 2]
        out.append(BoxPiece(np.array([thickness / 2, half_w, (z1 - z0) / 2]), SE3(_rz(th), pos)))
    return out


def bore_pieces(
    diameter_m: float, depth_m: float, chamfer_m: float, region: Region, n_sides: int = 24
) -> list[BoxPiece]:
    """Boxes forming a blind round hole (through if ``depth_m >= region.z_max``).

    Args:
        diameter_m: hole diameter (twice the polygon's apothem).
        depth_m: depth from the mouth to the floor.
        chamfer_m: 45° chamfer size at the mouth (0 for a sharp edge).
        region: the box's extent in the cavity frame.
        n_sides: number of polygon sides (at least 16).
    """
    if n_sides < 16:
        raise ValueError(f"a bore needs at least 16 sides, got {n_sides}")
    if diameter_m <= 0 or depth_m <= 0 or chamfer_m < 0:
        raise ValueError(
            f"bore needs diameter > 0, depth > 0, chamfer >= 0; got {diameter_m}, {depth_m}, "
            f"{chamfer_m}"
        )
    r, c, n = diameter_m / 2, chamfer_m, n_sides
    h = min(depth_m, region.z_max)
    if c >= h:
        raise ValueError(f"bore chamfer {c} m must be smaller than its depth {h} m")
    s = r + c + 0.002  # half-size of the square hole in the frame
    reach = s * np.sqrt(2.0) + 0.0005  # the rings fill the square's corners
    _check_room(reach / np.cos(np.pi / n), reach / np.cos(np.pi / n), region, "bore")
    pieces = frame_pieces(s, s, region)
    pieces += _ring(r, reach - r, c, h, n)
    if c > 0:
        pieces += _ring(r + c, reach - r - c, 0.0, c, n)
        t = 0.002
        half = np.array([(r + c + t) * np.tan(np.pi / n), c * np.sqrt(2.0) / 2, t / 2])
        for k in range(n):
            th = 2 * np.pi * k / n
            e_r = np.array([np.cos(th), np.sin(th), 0.0])
            e_t = np.array([-np.sin(th), np.cos(th), 0.0])
            e_z = np.array([0.0, 0.0, 1.0])
            u2 = (-e_r + e_z) / np.sqrt(2.0)
            u3 = (e_r + e_z) / np.sqrt(2.0)
            pos = (r + c / 2) * e_r + (c / 2) * e_z + (t / 2) * u3
            pieces.append(BoxPiece(half, SE3(np.column_stack([e_t, u2, u3]), pos)))
    floor = _aabb(-s, s, -s, s, h, region.z_max)
    if floor is not None:
        pieces.append(floor)
    return pieces


def _chamfer_slab(e_r: np.ndarray, inner_m: float, side_half_m: float, c: float) -> BoxPiece:
    """A 2 mm slab tilted 45° whose inner face runs from ``inner_m + c`` out from the axis
    along ``e_r`` at the mouth (z = 0) to ``inner_m`` at depth ``c``, ``side_half_m`` long."""
    t = 0.002
    e_z = np.array([0.0, 0.0, 1.0])
    e_t = np.cross(e_z, e_r)
    u2 = (-e_r + e_z) / np.sqrt(2.0)
    u3 = (e_r + e_z) / np.sqrt(2.0)
    pos = (inner_m + c / 2) * e_r + (c / 2) * e_z + (t / 2) * u3
    half = np.array([side_half_m, c * np.sqrt(2.0) / 2, t / 2])
    return BoxPiece(half, SE3(np.column_stack([e_t, u2, u3]), pos))


def slot_pieces(
    width_m: float, length_m: float, depth_m: float, region: Region, chamfer_m: float = 0.0
) -> list[BoxPiece]:
    """Boxes forming a rectangular pocket (width along A's x, length along y), with a 45°
    chamfer of ``chamfer_m`` round its mouth (0: a sharp edge): the walls of the
    ``w × l`` rectangle for ``z ∈ [c, h]``, the walls of the ``(w + 2c) × (l + 2c)`` mouth
    for ``z ∈ [0, c]`` and four tilted slabs whose inner faces are the chamfer planes."""
    if width_m <= 0 or length_m <= 0 or depth_m <= 0 or chamfer_m < 0:
        raise ValueError(
            f"slot needs width, length, depth > 0 and chamfer >= 0; got {width_m}, "
            f"{length_m}, {depth_m}, {chamfer_m}"
        )
    sx, sy, c = width_m / 2, length_m / 2, chamfer_m
    h = min(depth_m, region.z_max)
    if c >= h:
        raise ValueError(f"slot chamfer {c} m must be smaller than its depth {h} m")
    _check_room(sx + c, sy + c, region, "slot")
    if c > 0:
        pieces = frame_pieces(sx, sy, region, z0=c)
        pieces += frame_pieces(sx + c, sy + c, region, z1=c)
        for e_r, inner, side in (([1, 0], sx, sy), ([-1, 0], sx, sy), ([0, 1], sy, sx),
                                 ([0, -1], sy, sx)):  # fmt: skip
            pieces.append(_chamfer_slab(np.array([*e_r, 0.0]), inner, side + c + 0.002, c))
    else:
        pieces = frame_pieces(sx, sy, region)
    floor = _aabb(-sx, sx, -sy, sy, min(depth_m, region.z_max), region.z_max)
    if floor is not None:
        pieces.append(floor)
    return pieces
