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
#: wall left round a cavity's mouth, m (where the cavity does not run through its face)
WALL_M = 1e-3
#: a chamfer's slabs reach this far beyond the chamfered mouth (``_chamfer_slab``), m
CHAMFER_SLAB_REACH_M = 0.002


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
    x0, x1 = max(-sx, R.x_min), min(sx, R.x_max)  # a notch may run out of the region
    pieces = [
        _aabb(R.x_min, -sx, R.y_min, R.y_max, z0, z1),
        _aabb(sx, R.x_max, R.y_min, R.y_max, z0, z1),
        _aabb(x0, x1, R.y_min, -sy, z0, z1),
        _aabb(x0, x1, sy, R.y_max, z0, z1),
    ]
    return [p for p in pieces if p is not None]


def runs_through(half: float, lo: float, hi: float) -> bool:
    """Does a cavity of this half-extent along an axis span its whole face there (a notch
    open at both ends, like a key notch in a part's edge)?"""
    return half >= max(-lo, hi) - _EPS_M


def _check_room(
    half_x: float, half_y: float, region: Region, what: str, notch: bool = False
) -> None:
    """A wall of :data:`WALL_M` round the mouth (a ``notch`` may run through along x or y)."""
    rooms = []
    if not (notch and runs_through(half_x, region.x_min, region.x_max)):
        rooms += [-region.x_min - half_x, region.x_max - half_x]
    if not (notch and runs_through(half_y, region.y_min, region.y_max)):
        rooms += [-region.y_min - half_y, region.y_max - half_y]
    if rooms and min(rooms) < WALL_M:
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
    _check_room(sx + c, sy + c, region, "slot", notch=True)
    if c > 0 and (
        runs_through(sx, region.x_min, region.x_max) or runs_through(sy, region.y_min, region.y_max)
    ):
        raise ValueError("a slot that runs through its face (a notch) takes no chamfer")
    if c > 0:
        pieces = frame_pieces(sx, sy, region, z0=c)
        pieces += frame_pieces(sx + c, sy + c, region, z1=c)
        for e_r, inner, side in (([1, 0], sx, sy), ([-1, 0], sx, sy), ([0, 1], sy, sx),
                                 ([0, -1], sy, sx)):  # fmt: skip
            pieces.append(_chamfer_slab(np.array([*e_r, 0.0]), inner, side + c + 0.002, c))
    else:
        pieces = frame_pieces(sx, sy, region)
    floor = _aabb(max(-sx, region.x_min), min(sx, region.x_max), max(-sy, region.y_min),
                  min(sy, region.y_max), min(depth_m, region.z_max), region.z_max)  # fmt: skip
    if floor is not None:
        pieces.append(floor)
    return pieces


def bore_half_extent_m(diameter_m: float, chamfer_m: float, n_sides: int = 24) -> float:
    """Half the square a bore's pieces fill round its axis (without the wall), m."""
    s = diameter_m / 2 + chamfer_m + 0.002
    return (s * np.sqrt(2.0) + 0.0005) / np.cos(np.pi / n_sides)


@dataclass(frozen=True)
class CavityExtent:
    """A cavity to cut in a box: its frame ``T_O_A`` in the box frame, the half-extents of
    its pieces round its axis (mouth and chamfer included, no wall) and its depth, m."""

    T_O_A: SE3
    half_x_m: float
    half_y_m: float
    depth_m: float
    chamfered: bool = False


#: a latching slot's seat plate, below the slot's depth (the cavity is cut that much deeper)
LATCH_SEAT_T_M: float = 0.001


def cavity_extent(
    kind: str,
    T_O_A: SE3,
    depth_m: float,
    chamfer_m: float = 0.0,
    diameter_m: float | None = None,
    width_m: float | None = None,
    length_m: float | None = None,
    latched: bool = False,
) -> CavityExtent:
    """What a ``bore``, ``slot`` or ``socket`` cut needs in its box (the world builder cuts
    it so; the compiler checks it against the box and the other cavities with it): half its
    mouth's extents, and its depth, under a latching slot's seat plate included."""
    c = float(chamfer_m or 0.0)
    depth = float(depth_m) + (LATCH_SEAT_T_M if latched else 0.0)
    if kind == "bore":
        h = bore_half_extent_m(float(diameter_m or 0.0), c)
        return CavityExtent(T_O_A, h, h, depth, c > 0)
    hx, hy = float(width_m or 0.0) / 2 + c, float(length_m or 0.0) / 2 + c
    return CavityExtent(T_O_A, hx, hy, depth, c > 0)


@dataclass(frozen=True)
class Cell:
    """An axis-aligned block of a box (box frame, m) holding at most one cavity (its index
    in the list given to :func:`partition_box`, None for solid)."""

    lo: np.ndarray
    hi: np.ndarray
    cavity: int | None


def _cavity_bounds(size: np.ndarray, c: CavityExtent) -> tuple[np.ndarray, np.ndarray]:
    """The box-frame block a cavity's pieces and wall need, clipped to the box."""
    margin = WALL_M + (CHAMFER_SLAB_REACH_M if c.chamfered else 0.0)
    lo_A = np.array([-c.half_x_m - margin, -c.half_y_m - margin, 0.0])
    hi_A = np.array([c.half_x_m + margin, c.half_y_m + margin, c.depth_m])
    corners = np.array([[x, y, z] for x in (lo_A[0], hi_A[0]) for y in (lo_A[1], hi_A[1])
                        for z in (lo_A[2], hi_A[2])])  # fmt: skip
    pts = corners @ c.T_O_A.rotation.T + c.T_O_A.translation
    half = size / 2.0
    return np.maximum(pts.min(axis=0), -half), np.minimum(pts.max(axis=0), half)


def partition_box(size: np.ndarray, cavities: list[CavityExtent]) -> list[Cell]:
    """Split a box into blocks by planes that cut no cavity, until each block holds at most
    one cavity (a guillotine cut: a motherboard's slots side by side, a part's key notches
    in its edges). Each cavity is then cut in its own block as if that block were its box.

    Raises:
        ValueError: when two cavities (with their walls) overlap or no plane separates them.
    """
    size = np.asarray(size, dtype=float)
    bounds = [_cavity_bounds(size, c) for c in cavities]

    def split(lo: np.ndarray, hi: np.ndarray, items: list[int]) -> list[Cell]:
        if len(items) <= 1:
            return [Cell(lo, hi, items[0] if items else None)]
        for ax in range(3):
            cuts = sorted({float(bounds[i][k][ax]) for i in items for k in (0, 1)})
            for cut in cuts:
                if not lo[ax] + _EPS_M < cut < hi[ax] - _EPS_M:
                    continue
                left = [i for i in items if bounds[i][1][ax] <= cut + _EPS_M]
                right = [i for i in items if bounds[i][0][ax] >= cut - _EPS_M]
                if left and right and len(left) + len(right) == len(items):
                    hi_l, lo_r = hi.copy(), lo.copy()
                    hi_l[ax] = lo_r[ax] = cut
                    return split(lo, hi_l, left) + split(lo_r, hi, right)
        a, b = items[0], items[1]
        raise ValueError(
            f"cavities {a} and {b} (with a {WALL_M * 1e3:g} mm wall round each) overlap or "
            "cannot be separated by a plane through the box"
        )

    half = size / 2.0
    return split(-half, half, list(range(len(cavities))))
