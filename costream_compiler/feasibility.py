"""Physical feasibility of a task, checked when it compiles, each problem located.

The schema says a task is well formed; these checks say it could happen in the world.
They are general geometric tests on the Scene Summary and the compiled stages, with no
knowledge of particular objects:

* cavities the simulated world cannot build (runtime/sim/world_builder.py and cavities.py
  cut ``bore``, ``slot`` and ``socket`` cavities into a ``box``, axis-aligned, mouth on a
  face, not deeper than the box, with room for a 1 mm wall, several per box when planes
  separate them): anything else would compile and then fail when the world is built;
* a mesh path that does not exist, leaves the task's folder or is not a mesh;
* the robot's start configuration outside the calibrated joint limits;
* a grasp across a part wider than the gripper opens;
* an object inside the table (z < 0) or inside another object;
* an insertion of a peg wider than its bore or slot;
* a stage whose nominal motion is longer than any stage could run (a bound from the
  calibrated speeds), and TCP poses along a stage the arm cannot reach within its joint
  limits (:mod:`costream_compiler.reachability`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from costream_compiler.errors import Diagnostic, SourceLocation
from costream_compiler.schema.bounds import MAX_SIZE_M, MAX_STAGE_PATH_M
from costream_plan.se3 import SE3

#: Cavity types the simulated world can cut, and into which geometry.
BUILDABLE_CAVITIES = ("bore", "slot", "socket")
CAVITY_TYPES = ("bore", "slot", "socket")
#: Wall left around a cavity's mouth (cavities.py ``_check_room``), m.
CAVITY_WALL_M = 1e-3
#: A bore is a ring of this many boxes (cavities.py ``bore_pieces`` default).
BORE_SIDES = 24
#: Penetration tolerated between resting solids (contact, rounding), m.
OVERLAP_TOL_M = 1e-3
#: Mesh formats MuJoCo reads from a file.
MESH_SUFFIXES = (".obj", ".stl")
MAX_MESH_BYTES = 50_000_000
#: A TCP pose whose best IK solution stays farther than this is refused as unreachable.
REACH_REFUSE_M = 0.004
REACH_REFUSE_RAD = float(np.radians(3.0))
#: TCP poses sampled along each stage's motion for reachability (start, middle, end; the
#: start is the previous stage's end, or the robot's start pose, so it is not re-checked).
REACH_SAMPLES = 3

Locate = Callable[..., SourceLocation]


def _diag(msg: str, loc: SourceLocation, code: str = "infeasible", **kw: Any) -> Diagnostic:
    return Diagnostic(msg, loc, code=code, **kw)


# --- solids -------------------------------------------------------------------------------


def box_half(geom: Any) -> np.ndarray | None:
    """Half extents of a box, or of a cloth laid flat (its sheet as a thin box); else None."""
    if geom.type == "box":
        return np.asarray(geom.size, dtype=float) / 2
    if geom.type == "cloth":
        return np.array([geom.size[0], geom.size[1], geom.thickness], dtype=float) / 2
    return None


def support(geom: Any, R_W_O: np.ndarray, n_W: np.ndarray) -> float | None:
    """Half-extent of a box, cylinder or flat cloth along unit ``n_W`` (None for meshes)."""
    n = R_W_O.T @ n_W
    half = box_half(geom)
    if half is not None:
        return float(np.abs(n) @ half)
    if geom.type == "cylinder":
        nz = min(abs(float(n[2])), 1.0)
        return geom.height / 2 * nz + geom.radius * float(np.sqrt(1.0 - nz * nz))
    return None


def pad_chord(geom: Any, T_O_G: SE3) -> float:
    """How wide a box or cylinder is between the pads when the TCP is at ``T_O_G``: the
    longest chord along the closing axis (the TCP's y) through the pads' square (the TCP's
    x-z plane, :data:`~costream_runtime.gripper.PAD_HALF_M` either side). A part gripped
    by the pads' lower edge (a flat package) is held where its edge is, not at the TCP.

    A cloth is pinched, not spanned: where the line between the pads crosses its sheet the
    pads gather it and close on one layer, its ``thickness``."""
    from costream_runtime.gripper import MAX_WIDTH_M, PAD_HALF_M  # a Franka Hand fact, numpy only

    R, p = T_O_G.rotation, T_O_G.translation
    steps = np.linspace(-PAD_HALF_M, PAD_HALF_M, 7)
    if geom.type == "cloth":  # the open pads' span: does the sheet lie between them?
        open_half = MAX_WIDTH_M / 2
        reach = [
            _segment_in_box(box_half(geom), p + a * R[:, 0] + b * R[:, 2], R[:, 1], open_half)
            for a in steps
            for b in steps
        ]
        return float(geom.thickness) if max(reach) > 0.0 else 0.0
    return max(chord(geom, p + a * R[:, 0] + b * R[:, 2], R[:, 1]) for a in steps for b in steps)


def _clip_slabs(
    half: Any, axes: Any, p: np.ndarray, u: np.ndarray, lo: float, hi: float
) -> tuple[float, float]:
    """The part ``[lo, hi]`` of the line ``p + t u`` between the slabs ``|x_i| <= half[i]``
    for ``i`` in ``axes`` (empty: ``lo >= hi``)."""
    for i in axes:
        if abs(u[i]) < 1e-12:
            if abs(p[i]) > half[i]:
                return 0.0, 0.0
            continue
        t0, t1 = sorted(((-half[i] - p[i]) / u[i], (half[i] - p[i]) / u[i]))
        lo, hi = max(lo, t0), min(hi, t1)
    return lo, hi


def _segment_in_box(half: Any, p: np.ndarray, u: np.ndarray, t_max: float) -> float:
    """Length of the segment ``p + t u``, ``|t| <= t_max``, inside the box of ``half``."""
    lo, hi = _clip_slabs(half, range(3), p, u, -t_max, t_max)
    return float(max(0.0, hi - lo))


def chord(geom: Any, p: np.ndarray, u: np.ndarray) -> float:
    """Length of the line ``p + t u`` (object frame, unit ``u``) inside a box or cylinder."""
    half = box_half(geom)
    if half is not None:
        lo, hi = _clip_slabs(half, range(3), p, u, -np.inf, np.inf)
    else:
        lo, hi = _clip_slabs(np.array([0.0, 0.0, geom.height / 2]), (2,), p, u, -np.inf, np.inf)
    if lo >= hi:
        return 0.0
    if geom.type == "cylinder":
        a = u[0] ** 2 + u[1] ** 2
        b = 2 * (p[0] * u[0] + p[1] * u[1])
        c = p[0] ** 2 + p[1] ** 2 - geom.radius**2
        if a < 1e-12:
            if c > 0:
                return 0.0
        else:
            disc = b * b - 4 * a * c
            if disc < 0:
                return 0.0
            r = np.sqrt(disc)
            lo, hi = max(lo, (-b - r) / (2 * a)), min(hi, (-b + r) / (2 * a))
    return float(max(0.0, hi - lo))


def _axes(geom: Any, R: np.ndarray) -> list[np.ndarray]:
    return [R[:, i] for i in range(3)] if box_half(geom) is not None else [R[:, 2]]


def penetration(o1: Any, o2: Any) -> float | None:
    """Smallest overlap of two solids' projections over candidate separating axes, m
    (<= 0: separated). Exact for two boxes; for cylinders the axes of both, their cross
    products and the centre line, which errs towards 'separated'. None for meshes."""
    T1, T2 = o1.pose.to_se3(), o2.pose.to_se3()
    if o1.geometry.type == "mesh" or o2.geometry.type == "mesh":
        return None
    a1, a2 = _axes(o1.geometry, T1.rotation), _axes(o2.geometry, T2.rotation)
    cands = [*a1, *a2, T2.translation - T1.translation]
    cands += [np.cross(x, y) for x in a1 for y in a2]
    cands += [np.eye(3)[i] for i in range(3)]
    best = np.inf
    d = T2.translation - T1.translation
    for n in cands:
        norm = float(np.linalg.norm(n))
        if norm < 1e-9:
            continue
        n = n / norm
        s1 = support(o1.geometry, T1.rotation, n)
        s2 = support(o2.geometry, T2.rotation, n)
        assert s1 is not None and s2 is not None
        best = min(best, s1 + s2 - abs(float(d @ n)))
    return best


def _cavities(obj: Any) -> list[tuple[int, Any]]:
    return [(j, a) for j, a in enumerate(obj.affordances) if a.type in CAVITY_TYPES]


def _in_cavity(host: Any, guest: Any) -> bool:
    """Is ``guest``'s centre inside (or above the mouth of) a cavity of ``host``?"""
    T_W_O = host.pose.to_se3()
    for _, a in _cavities(host):
        T_W_A = T_W_O @ a.pose.to_se3()
        p = T_W_A.inverse() @ guest.pose.to_se3().translation
        if a.type == "bore":
            inside = float(np.hypot(p[0], p[1])) <= (a.diameter or 0) / 2 + (a.chamfer or 0)
        else:
            c = a.chamfer or 0.0
            inside = abs(p[0]) <= (a.width or 0) / 2 + c and abs(p[1]) <= (a.length or 0) / 2 + c
        if inside:
            return True
    return False


# --- scene checks -------------------------------------------------------------------------


def _check_cavities(scene: Any, loc: Locate) -> list[Diagnostic]:
    out = []
    for i, obj in enumerate(scene.objects):
        cavs = _cavities(obj)
        before = len(out)
        for j, a in cavs:
            at = loc("objects", i, "affordances", j)
            if a.type not in BUILDABLE_CAVITIES:
                out.append(
                    _diag(
                        f"a '{a.type}' cavity cannot be built in the simulated world",
                        loc("objects", i, "affordances", j, "type"),
                        choices=BUILDABLE_CAVITIES,
                        code="unbuildable",
                    )
                )
                continue
            if obj.geometry.type != "box":
                out.append(
                    _diag(
                        f"a {a.type} can only be cut into a box; object '{obj.id}' is a "
                        f"{obj.geometry.type}",
                        at,
                        code="unbuildable",
                    )
                )
                continue
            out += _check_cavity_fit(obj, a, loc, i, j)
        if len(cavs) > 1 and obj.geometry.type == "box" and len(out) == before:
            out += _check_cavities_apart(obj, cavs, loc, i)
    return out


def _check_cavities_apart(obj: Any, cavs: list[tuple[int, Any]], loc: Locate, i: int):
    """Several cavities in one box: planes must separate them, with a wall round each (the
    simulated world cuts each in its own block, runtime/sim/cavities.py ``partition_box``)."""
    from costream_runtime.sim.cavities import cavity_extent, partition_box  # numpy only

    extents = [
        cavity_extent(a.type, a.pose.to_se3(), a.depth or 0.0, a.chamfer or 0.0, a.diameter,
                      a.width, a.length, latched=a.latch is not None)
        for _, a in cavs
    ]  # fmt: skip
    try:
        partition_box(np.asarray(obj.geometry.size, float), extents)
    except ValueError:
        ids = ", ".join(f"'{a.id}'" for _, a in cavs)
        return [
            _diag(
                f"the cavities {ids} of '{obj.id}' overlap, or no plane through the box "
                f"separates them with a {CAVITY_WALL_M * 1e3:g} mm wall round each (the "
                "simulated world cuts each in its own block)",
                loc("objects", i, "affordances", cavs[-1][0]),
                code="unbuildable",
            )
        ]
    return []


def _check_cavity_fit(obj: Any, a: Any, loc: Locate, i: int, j: int) -> list[Diagnostic]:
    size = np.asarray(obj.geometry.size, float)
    T_O_A = a.pose.to_se3()
    R = T_O_A.rotation
    pose_at = loc("objects", i, "affordances", j, "pose")
    if not np.allclose(np.abs(R), np.round(np.abs(R)), atol=1e-6):
        return [
            _diag(
                "a cavity's axes must be aligned with its box's axes (the simulated world "
                "cuts no tilted holes)",
                pose_at,
                code="unbuildable",
            )
        ]
    h_A = np.abs(R.T) @ (size / 2.0)
    c_A = R.T @ (-T_O_A.translation)
    lo, hi = c_A - h_A, c_A + h_A
    if abs(lo[2]) > 1e-6:
        return [
            _diag(
                f"the cavity's mouth must lie on a face of the box with z pointing into it "
                f"(the nearest face is {lo[2]:+.4f} m along the cavity's z)",
                pose_at,
                code="unbuildable",
            )
        ]
    body_depth = float(hi[2])
    from costream_runtime.sim.cavities import LATCH_SEAT_T_M  # numpy only

    cut = (a.depth or 0.0) + (LATCH_SEAT_T_M if getattr(a, "latch", None) else 0.0)
    if a.depth is not None and cut > body_depth + 1e-9:
        return [
            _diag(
                f"{a.type} depth {a.depth:g} m"
                + (
                    f" and its latch's {LATCH_SEAT_T_M * 1e3:g} mm seat plate"
                    if cut > a.depth
                    else ""
                )
                + f" is deeper than the body it is cut into ({body_depth:g} m along the "
                "cavity's z)",
                loc("objects", i, "affordances", j, "depth"),
            )
        ]
    c = a.chamfer or 0.0
    if c >= min(a.depth or 0, body_depth):
        return [
            _diag(
                f"{a.type} chamfer {c:g} m must be smaller than its depth",
                loc("objects", i, "affordances", j, "chamfer"),
            )
        ]
    if a.type == "bore":
        from costream_runtime.sim.cavities import bore_half_extent_m  # numpy only

        r = (a.diameter or 0) / 2
        half_x = half_y = bore_half_extent_m(a.diameter or 0.0, c, BORE_SIDES)
        what = f"a {2 * r * 1000:g} mm bore"
    else:
        half_x, half_y = (a.width or 0) / 2 + c, (a.length or 0) / 2 + c
        what = f"a {a.width:g} m x {a.length:g} m slot"
    from costream_runtime.sim.cavities import runs_through  # numpy only

    notch = a.type != "bore"  # a slot or socket may run through its face (a notch)
    rooms = [float("inf")]
    if not (notch and runs_through(half_x, lo[0], hi[0])):
        rooms += [-lo[0] - half_x, hi[0] - half_x]
    if not (notch and runs_through(half_y, lo[1], hi[1])):
        rooms += [-lo[1] - half_y, hi[1] - half_y]
    room = min(rooms)
    if room < CAVITY_WALL_M:
        return [
            _diag(
                f"{what} does not fit in the face of '{obj.id}' with a 1 mm wall (the box "
                f"spans x [{lo[0]:.4f}, {hi[0]:.4f}], y [{lo[1]:.4f}, {hi[1]:.4f}] m in the "
                "cavity frame)",
                loc("objects", i, "affordances", j),
            )
        ]
    return []


def _check_meshes(scene: Any, loc: Locate, task_dir: Path) -> list[Diagnostic]:
    from costream_plan.safe_io import SafeIOError, read_bytes_file, resolve_path

    out = []
    for i, obj in enumerate(scene.objects):
        if obj.geometry.type != "mesh":
            continue
        at = loc("objects", i, "geometry", "path")
        rel = obj.geometry.path
        try:
            path = resolve_path(task_dir / rel, what="mesh path") if "\x00" not in rel else None
        except SafeIOError as e:
            out.append(_diag(f"mesh path '{rel}': {e.message}", at, code="bad-path"))
            continue
        if path is None or Path(rel).is_absolute() or not path.is_relative_to(task_dir):
            out.append(
                _diag(
                    f"mesh path '{rel}' must be relative and inside the task's folder",
                    at,
                    code="path-escape",
                )
            )
            continue
        if path.suffix.lower() not in MESH_SUFFIXES:
            out.append(
                _diag(
                    f"mesh file '{rel}' is not a mesh format MuJoCo reads",
                    at,
                    choices=MESH_SUFFIXES,
                    code="not-mesh",
                )
            )
            continue
        try:
            raw = read_bytes_file(path, what="mesh file", max_bytes=MAX_MESH_BYTES)
        except SafeIOError as e:
            out.append(_diag(f"mesh file '{rel}': {e.message}", at, code="missing-file"))
            continue
        if not _looks_like_mesh(raw, path.suffix.lower()):
            out.append(
                _diag(
                    f"mesh file '{rel}' is not a valid {path.suffix.lower()[1:].upper()} mesh",
                    at,
                    code="not-mesh",
                )
            )
            continue
        span = _mesh_span_m(raw, path.suffix.lower(), obj.geometry.scale)
        if not span <= MAX_SIZE_M:
            out.append(
                _diag(
                    f"mesh '{rel}' spans {span:.4g} m at scale {obj.geometry.scale:g}, more than "
                    f"the {MAX_SIZE_M:g} m a part may (the bounds table)",
                    loc("objects", i, "geometry", "scale"),
                )
            )
    return out


def _mesh_span_m(raw: bytes, suffix: str, scale: float) -> float:
    """The largest extent of a mesh's finite vertices about its origin, scaled, m."""
    from costream_compiler.mesh_inline import _obj_vertices, _stl_vertices

    v = _stl_vertices(raw) if suffix == ".stl" else _obj_vertices(raw.decode("utf-8", "replace"))
    v = v[np.all(np.isfinite(v), axis=1)]
    if not len(v):
        return 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        return float(2 * np.max(np.abs(v)) * abs(scale))


def _looks_like_mesh(raw: bytes, suffix: str) -> bool:
    if suffix == ".stl":
        if len(raw) >= 84 and 84 + 50 * struct.unpack_from("<I", raw, 80)[0] == len(raw):
            return True  # binary STL: header, count, 50 bytes per triangle
        head = raw[:1000].lstrip().lower()
        return head.startswith(b"solid") and b"facet" in raw[:100_000].lower()
    text = raw[:2_000_000].decode("utf-8", "replace")
    lines = text.splitlines()
    verts = sum(1 for ln in lines if ln.startswith("v "))
    faces = sum(1 for ln in lines if ln.startswith("f "))
    return verts >= 4 and faces >= 1


def _check_robot(scene: Any, loc: Locate, cal: Any) -> list[Diagnostic]:
    out = []
    lo, hi = cal.hardware.joint_position_min_rad, cal.hardware.joint_position_max_rad
    for k, qk in enumerate(scene.robot.q):
        if not lo[k] <= qk <= hi[k]:
            out.append(
                _diag(
                    f"joint {k + 1} at {qk:g} rad is outside the calibrated limits "
                    f"[{lo[k]:g}, {hi[k]:g}] rad",
                    loc("robot", "q", k),
                )
            )
    return out


def _check_grasps(scene: Any, loc: Locate, cal: Any) -> list[Diagnostic]:
    out = []
    max_open = float(cal.hardware.gripper_max_width_m)
    for i, obj in enumerate(scene.objects):
        if obj.geometry.type == "mesh":
            continue
        for j, g in enumerate(obj.grasps):
            T_O_G = g.pose.to_se3()
            # the fingers close along the TCP's y axis, the pads square round the TCP
            width = pad_chord(obj.geometry, T_O_G)
            if width <= 0.0:
                out.append(
                    _diag(
                        f"grasp '{g.id}' closes the pads on nothing: no part of '{obj.id}' "
                        "lies between them (the pads are 18 mm square, centred on the TCP)",
                        loc("objects", i, "grasps", j, "pose"),
                    )
                )
            elif width > max_open + 1e-9:
                out.append(
                    _diag(
                        f"grasp '{g.id}' closes the fingers across {width * 1000:.1f} mm of "
                        f"'{obj.id}', wider than the gripper opens ({max_open * 1000:g} mm)",
                        loc("objects", i, "grasps", j, "pose"),
                    )
                )
    return out


#: How many of an object's stated pose sigmas a believed overlap may come from.
POSE_SIGMAS = 3.0
#: ... but two fixed objects overlap by at most this for their uncertainty, m.
FIXED_OVERLAP_SLACK_M = 0.005


def _pose_slack_m(o: Any, reach_m: float) -> float:
    """How far a believed pose may be off by the object's own stated uncertainty
    (``geometry_source``): a perceived part 1 mm inside the table is noise, not an error."""
    src = getattr(o, "geometry_source", None)
    s_m = float(getattr(src, "pose_sigma_m", 0.0) or 0.0)
    s_rad = float(np.radians(getattr(src, "pose_sigma_deg", 0.0) or 0.0))
    return POSE_SIGMAS * (s_m + s_rad * abs(reach_m))


def _extent(o: Any) -> float:
    """The largest half-extent of an object (m; 0 for meshes), the lever of a rotation error."""
    R = o.pose.to_se3().rotation
    vals = [support(o.geometry, R, e) for e in np.eye(3)]
    return max((v for v in vals if v is not None), default=0.0)


def _check_placement(scene: Any, loc: Locate) -> list[Diagnostic]:
    out = []
    held = scene.robot.held_object
    objs = [(i, o) for i, o in enumerate(scene.objects) if o.id != held]
    for i, o in objs:
        T = o.pose.to_se3()
        s = support(o.geometry, T.rotation, np.array([0.0, 0.0, 1.0]))
        # a tilt error lowers the far edge of a wide part: its lever is the part's extent
        if s is not None and T.translation[2] - s < -(OVERLAP_TOL_M + _pose_slack_m(o, _extent(o))):
            out.append(
                _diag(
                    f"object '{o.id}' reaches {(s - T.translation[2]) * 1000:.1f} mm below "
                    "the table top (z = 0)",
                    loc("objects", i, "pose", "pos"),
                )
            )
    for n, (_, a) in enumerate(objs):
        for j, b in objs[n + 1 :]:
            pen = penetration(a, b)
            slack = _pose_slack_m(a, _extent(a)) + _pose_slack_m(b, _extent(b))
            if a.fixed and b.fixed:  # two fixtures cannot stand in each other, however unsure
                slack = min(slack, FIXED_OVERLAP_SLACK_M)
            if pen is None or pen <= OVERLAP_TOL_M + slack:
                continue
            if _in_cavity(a, b) or _in_cavity(b, a):
                continue  # a part in a holder (feasibility_platform checks it fits)
            out.append(
                _diag(
                    f"object '{b.id}' overlaps object '{a.id}' by {pen * 1000:.1f} mm",
                    loc("objects", j, "pose", "pos"),
                )
            )
    return out


def scene_diagnostics(scene: Any, loc: Locate, cal: Any, task_dir: Path) -> list[Diagnostic]:
    """Every scene-level feasibility problem (``loc(*path)`` locates a scene field)."""
    from costream_compiler.feasibility_platform import scene_platform_diagnostics

    return [
        *_check_robot(scene, loc, cal),
        *_check_cavities(scene, loc),
        *_check_meshes(scene, loc, task_dir),
        *_check_grasps(scene, loc, cal),
        *_check_placement(scene, loc),
        *scene_platform_diagnostics(scene, loc, cal),
    ]


# --- stage checks -------------------------------------------------------------------------


def _peg_cross_section(obj: Any, T_O_tool: SE3) -> tuple[float, float, float] | None:
    """(half x, half y, radius) of the held solid across the tool frame's z, when that z is
    along one of its axes (a peg inserted straight), else None."""
    R_T_O = T_O_tool.rotation.T
    geom = obj.geometry
    if geom.type == "mesh":
        return None
    zs = [R_T_O @ ax for ax in _axes(geom, np.eye(3))]
    if not any(abs(abs(float(z[2])) - 1.0) < 1e-3 for z in zs):
        return None
    hx = support(geom, R_T_O, np.array([1.0, 0.0, 0.0]))
    hy = support(geom, R_T_O, np.array([0.0, 1.0, 0.0]))
    assert hx is not None and hy is not None
    radius = geom.radius if geom.type == "cylinder" else float(np.hypot(hx, hy))
    return hx, hy, radius


def _check_peg(k: int, st: Any, res: Any, locate: Locate) -> list[Diagnostic]:
    if st.kind != "insert" or "." not in (st.frames.tool or "") or not st.target:
        return []
    peg_id, _, _ = st.frames.tool.partition(".")
    host_id, _, aff_id = st.target.partition(".")
    peg, host = res.objects.get(peg_id), res.objects.get(host_id)
    if peg is None or host is None:
        return []
    aff = next((a for a in host.affordances if a.id == aff_id), None)
    if aff is None or aff.type not in ("bore", "slot"):
        return []
    sec = _peg_cross_section(peg, res.part_in_object(st.frames.tool))
    if sec is None:
        return []
    hx, hy, radius = sec
    if aff.type == "bore" and aff.diameter is not None and radius > aff.diameter / 2 + 1e-9:
        return [
            _diag(
                f"'{peg_id}' is {2 * radius * 1000:.2f} mm across but bore '{st.target}' is "
                f"{aff.diameter * 1000:.2f} mm: the peg cannot enter",
                locate(k, "target"),
            )
        ]
    if aff.type == "slot" and aff.width is not None and aff.length is not None:
        fits = (hx <= aff.width / 2 + 1e-9 and hy <= aff.length / 2 + 1e-9) or (
            hy <= aff.width / 2 + 1e-9 and hx <= aff.length / 2 + 1e-9
        )
        if not fits:
            return [
                _diag(
                    f"'{peg_id}' is {2 * hx * 1000:.1f} x {2 * hy * 1000:.1f} mm across but slot "
                    f"'{st.target}' is {aff.width * 1000:.1f} x {aff.length * 1000:.1f} mm",
                    locate(k, "target"),
                )
            ]
    return []


def max_stage_duration_s(cal: Any, speed: str) -> float:
    """Longest nominal motion a stage at ``speed`` may have: MAX_STAGE_PATH_M at the
    calibrated speed, a half turn at the calibrated angular speed, ramps and a long dwell."""
    sp = cal.speed[speed]
    ramps = 2 * sp.v_mps / sp.a_mps2 + 2 * sp.w_radps / sp.alpha_radps2
    return MAX_STAGE_PATH_M / sp.v_mps + np.pi / sp.w_radps + ramps + max(cal.dwell_s.values())


def _check_motion(k: int, st: Any, packet: dict[str, Any], cal: Any, locate: Locate):  # type: ignore[no-untyped-def]
    m = packet["motion"]
    at = locate(k, "execution")
    out = []
    if m["path_length_m"] > MAX_STAGE_PATH_M:
        out.append(
            _diag(
                f"stage '{st.name}' moves {m['path_length_m']:.3g} m in one motion, more than "
                f"the {MAX_STAGE_PATH_M:g} m a stage may",
                at,
            )
        )
    bound = max_stage_duration_s(cal, st.execution.speed)
    if m["duration_s"] > bound:
        out.append(
            _diag(
                f"stage '{st.name}' would take {m['duration_s']:.4g} s at speed "
                f"'{st.execution.speed}', more than the {bound:.0f} s any stage may run",
                at,
            )
        )
    return out


def stage_tcp_targets(packet: dict[str, Any], n: int = REACH_SAMPLES) -> list[tuple[float, SE3]]:
    """(time into the motion, TCP pose in the world) at ``n`` points of a stage.

    A packet's motion samples are the TCP's in the task frame (``T_I_tcp = T_I_tool
    T_tool_tcp``, right-multiplied when the stage compiled), so the TCP is the anchor
    times a sample."""
    T_W_I = SE3.from_dict(packet["anchor"])
    m = packet["motion"]
    t, pos, quat = m["t"], m["pos"], m["quat_wxyz"]
    idx = sorted({round(x) for x in np.linspace(0, len(t) - 1, n)})
    return [(t[i], T_W_I @ SE3.from_pos_quat(pos[i], quat[i])) for i in idx]


def _check_reach(
    k: int, st: Any, packet: dict[str, Any], arm: Any, seeds: list[np.ndarray], locate: Locate
) -> list[Diagnostic]:
    from costream_compiler.reachability import solve_ik

    for n, (t_s, T_W_tcp) in enumerate(stage_tcp_targets(packet)):
        if n == 0:
            continue  # where stage k starts, stage k-1 ended (or the robot's start pose)
        r = solve_ik(arm, T_W_tcp, seeds)
        # refuse only what is clearly out of reach: a pose within the runtime's motion
        # tolerance of one the arm can take is not worth a refusal
        near = r.position_error_m <= REACH_REFUSE_M and r.rotation_error_rad <= REACH_REFUSE_RAD
        if not r.ok and not near:
            p = ", ".join(f"{v:.3f}" for v in T_W_tcp.translation)
            return [
                _diag(
                    f"stage '{st.name}' needs the TCP at [{p}] m ({t_s:.2f} s into its motion), "
                    "which the arm cannot reach within its joint limits (closest "
                    f"{r.position_error_m * 1000:.0f} mm / {np.degrees(r.rotation_error_rad):.0f}"
                    " deg away)",
                    locate(k, "target") if st.target else locate(k, "execution"),
                    code="unreachable",
                )
            ]
        seeds[0] = r.q  # warm start along the task
    return []


def stage_diagnostics(
    stages: list[Any], packets: list[dict[str, Any]], res: Any, cal: Any, q_start: Any,
    locate: Locate,
) -> list[Diagnostic]:  # fmt: skip
    """Feasibility of compiled stages (``locate(k, *path)`` locates a field of stage k)."""
    from costream_compiler.reachability import Arm

    arm = Arm.from_calibration(cal)
    seeds = [np.asarray(q_start, float), np.asarray(cal.home_q, float)]
    from costream_compiler.feasibility_platform import stage_platform_diagnostics

    out: list[Diagnostic] = stage_platform_diagnostics(stages, packets, res, cal, locate)
    for k, (st, packet) in enumerate(zip(stages, packets, strict=True)):
        out += _check_peg(k, st, res, locate)
        out += _check_motion(k, st, packet, cal, locate)
        out += _check_reach(k, st, packet, arm, seeds, locate)
    return out
