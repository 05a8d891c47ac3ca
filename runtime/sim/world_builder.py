"""Builds the simulated MuJoCo world from a plan's Scene Summary (via ``mujoco.MjSpec``).

The world is the packaged Franka Panda (``assets/franka_panda.xml``, base at the world
origin) plus a floor plane at z = 0, a light, three cameras (:data:`CAMERAS`: ``overview``,
the robot and its workspace at three quarters; ``side``; ``closeup``, the task frame at
about 0.4 m, aimed at ``camera_focus_W``) and one body per scene object:

* ``box`` → a box geom, or, when the object has a ``bore`` or ``slot`` affordance, the box
  with that cavity cut physically (:mod:`costream_runtime.sim.cavities`);
* ``cylinder`` (axis = local z), ``sphere`` and convex ``mesh`` (file path relative to the
  plan, optional ``scale``) geoms;
* ``cloth`` → a MuJoCo flex, not a body: a ``flexcomp`` grid laid flat in the object's x-y
  plane (one 3-DOF vertex body each, the mass shared among them, inextensible edges, a
  layer of the cloth's thickness, no self-collision), ``<object>/flex``;
* a free joint unless the object is ``fixed``; the body's inertia is that of the solid
  primitive with the scene's mass (so a held drill bit's density is mass / volume);
* per spring-loaded ``button`` affordance (``travel``, ``stiffness``, ``diameter``) a push
  button: a cap body (``<object>/<affordance>``, a cylinder of the button's diameter whose top
  face is the affordance origin at rest, :data:`BUTTON_CAP_MASS_KG`) on a slide joint
  (``<object>/<affordance>/travel``) along the affordance z, child of the object's body. The
  joint's spring (``stiffness``, ``springref`` 0) holds the cap out; its range ``[0, travel]``
  is the travel stop, a limit constraint as stiff as the contacts. The spring is integrated
  explicitly, so a stiff one gets joint armature (plunger inertia) that keeps its natural
  frequency under :data:`BUTTON_MAX_OMEGA_DT` per step; the joint is critically damped for
  that moving mass. The cap slides in its housing: contacts between cap and housing are
  excluded, everything else touches it by friction like any object geom.

Contacts (DESIGN §5): every object geom and the floor get ``solref = (0.002, 1)`` and
``solimp = (0.99, 0.999, 0.0001, 0.5, 2)`` — the fingertip pads carry the same in the robot
file — so a 0.5 mm diametral clearance is resolved (µm penetration). Object geoms have
priority 0 and condim 3: pad contacts take the pads' friction (1.0) and condim 4. World
geoms carry :data:`WORLD_CONAFFINITY` (the robot's geoms and the pads' convex meshes touch
them), a cloth :data:`CLOTH_CONAFFINITY` (the robot's geoms and the pads' boxes touch it).

Free parts: each rotational degree of freedom gets the armature that floors the part's
inertia about its body axes at a quarter of its largest principal inertia, and the model's
constants are recomputed (:func:`floor_spin_inertia`; a slender part's tiny spin inertia
otherwise softens all its contacts).

World options (DESIGN §5): dt = 1 ms, Newton solver, elliptic cone, impratio 10,
50 iterations, tolerance 1e-8, ``implicitfast``; multi-CCD (multi-contact) stays enabled.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from costream_plan.cloth import grid_counts
from costream_plan.se3 import SE3, matrix_to_quat_wxyz
from costream_runtime.robot_model import ARM_JOINT_NAMES, FINGER_JOINT_NAMES, panda_asset_path
from costream_runtime.sim.cavities import (
    LATCH_SEAT_T_M,
    WALL_M,
    BoxPiece,
    CavityExtent,
    Region,
    bore_pieces,
    cavity_extent,
    partition_box,
    slot_pieces,
)

TIGHT_SOLREF: tuple[float, float] = (0.002, 1.0)
TIGHT_SOLIMP: tuple[float, float, float, float, float] = (0.99, 0.999, 0.0001, 0.5, 2.0)
OBJECT_FRICTION: tuple[float, float, float] = (0.3, 0.005, 0.0001)
FLOOR_FRICTION: tuple[float, float, float] = (0.8, 0.005, 0.0001)
CAVITY_TYPES: tuple[str, ...] = ("bore", "slot", "socket")
GEOMETRY_TYPES: tuple[str, ...] = ("box", "cylinder", "sphere", "mesh", "cloth")
#: a cloth's contacts: softer than the rigid parts' (a fabric layer gives), MuJoCo solref
CLOTH_SOLREF: tuple[float, float] = (0.02, 1.0)
#: damping of a cloth's inextensible edges (their equality constraints), s
CLOTH_EDGE_DAMPING: float = 0.002
PAD_GEOMS: tuple[str, ...] = ("panda_leftfinger_pad", "panda_rightfinger_pad")
#: the same pads as a cloth meets them (boxes; see the robot file)
CLOTH_PAD_GEOMS: tuple[str, ...] = ("panda_leftfinger_pad_cloth", "panda_rightfinger_pad_cloth")
#: collision bits (robot file: robot geoms contype 2 / conaffinity 1, rigid-part pads 8 / 0,
#: cloth pads 4 / 4): world geoms are touched by the robot (1) and the rigid-part pads (8);
#: a cloth by the world and the robot (1) and the cloth pads (4)
WORLD_CONAFFINITY: int = 1 | 8
CLOTH_CONAFFINITY: int = 1 | 4
CAMERAS: tuple[str, ...] = ("overview", "side", "closeup")
#: where the overview camera looks (the workspace in front of the robot, world frame, m)
OVERVIEW_TARGET_W: tuple[float, float, float] = (0.3, 0.0, 0.32)
#: the close-up camera's offset from its focus point (world axes, m: ~0.4 m away, from the
#: front right and above, so the hand does not hide a cavity below it)
CLOSEUP_OFFSET_W: tuple[float, float, float] = (0.24, -0.19, 0.14)
BUTTON_CAP_MASS_KG: float = 0.01
BUTTON_CAP_SKIRT_M: float = 0.008  # cap length beyond its travel (hidden in the housing)
#: the spring is integrated explicitly: a stiff one gets joint armature (plunger inertia) so
#: that its natural frequency with the cap stays at most this many radians per time step
BUTTON_MAX_OMEGA_DT: float = 0.5
#: a latching slot (``latch``): its seat plate's thickness, the seat's mass, how much the
#: seat's spring force rises over its stroke (a fraction of the seating force), the gap
#: between the slot's end (its chamfer's edge) and a latch's hinge line, the hinge's
#: height over the mouth, a latch arm's thickness and mass, its tab's thickness, and how
#: far a latch stands open (it closes as the seat goes down: a linkage, an equality
#: constraint between the two joints)
LATCH_SEAT_MASS_KG: float = 0.05
LATCH_SPRING_RISE: float = 0.1
LATCH_GAP_M: float = 0.0005
LATCH_HINGE_LIFT_M: float = 0.0005
LATCH_ARM_T_M: float = 0.002
LATCH_ARM_MASS_KG: float = 0.005
LATCH_TAB_T_M: float = 0.0015
LATCH_OPEN_DEG: float = 35.0


class SceneError(ValueError):
    """The Scene Summary cannot be built into a world (the message says where and why)."""


@dataclass(frozen=True)
class RobotIds:
    """MuJoCo indices of the robot's parts."""

    arm_qposadr: np.ndarray
    arm_dofadr: np.ndarray
    arm_actuator_ids: np.ndarray
    finger_qposadr: np.ndarray
    finger_dofadr: np.ndarray
    gripper_actuator_id: int
    tcp_site_id: int
    flange_site_id: int
    gelsight_site_id: int
    pad_geom_ids: tuple[int, ...]
    finger_body_ids: tuple[int, ...]


@dataclass(frozen=True)
class ButtonIds:
    """MuJoCo indices of one spring-loaded button (sim ground truth for the judge).

    ``qposadr`` holds the cap's travel in metres (0 at rest, ``travel`` at the stop).
    """

    body_id: int
    geom_ids: tuple[int, ...]
    joint_id: int
    qposadr: int
    travel_m: float


@dataclass(frozen=True)
class LatchIds:
    """MuJoCo indices of one latching slot (sim ground truth for the judge; the backend's
    detent keeps the seat down once it went to :data:`LATCH_DETENT_FRACTION` of its
    travel). ``seat_qposadr`` holds the seat's travel (0 at rest, ``travel_m`` at the
    slot's depth); ``hinge_qposadr`` the two latches' angles (0 open, ``closed_rad`` shut)."""

    seat_joint_id: int
    seat_qposadr: int
    travel_m: float
    hinge_qposadr: tuple[int, int]
    closed_rad: tuple[float, float]
    geom_ids: tuple[int, ...]


#: the seat latches (the detent catches it) once it went this far of its travel
LATCH_DETENT_FRACTION: float = 0.95


def apply_detents(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    watch: list[tuple[str, LatchIds]],
    latched: dict[str, bool],
) -> bool:
    """The latching slots' detents, after a step: once a seat went
    :data:`LATCH_DETENT_FRACTION` of its travel down it cannot come back up (its joint's
    rest stop moves to where it is), so its latches stay shut over the part. Marks
    ``latched[ref]``; returns whether any caught this step."""
    caught = False
    for ref, lt in watch:
        x = float(data.qpos[lt.seat_qposadr])
        if not latched[ref] and x >= LATCH_DETENT_FRACTION * lt.travel_m:
            latched[ref] = True
            model.jnt_range[lt.seat_joint_id, 0] = x
            caught = True
    return caught


@dataclass(frozen=True)
class ClothIds:
    """A cloth's flex: its id, its vertices and their places on the flat sheet.

    Attributes:
        flex_id: the MuJoCo flex.
        vert_adr: its first vertex in ``flexvert_xpos``.
        vert_num: how many vertices it has.
        body_ids: the vertex bodies (each carries its share of the mass).
        rest_O: (n, 3) the vertices laid flat, in the object frame (the sheet's centre).
    """

    flex_id: int
    vert_adr: int
    vert_num: int
    body_ids: np.ndarray
    rest_O: np.ndarray


def fit_pose(rest_O: np.ndarray, points_W: np.ndarray) -> SE3:
    """The rigid pose ``T_W_O`` that best maps ``rest_O`` onto ``points_W`` (least squares,
    Kabsch): a deformed cloth's frame, the flat sheet's best fit to where its vertices are."""
    a, b = rest_O.mean(axis=0), points_W.mean(axis=0)
    H = (rest_O - a).T @ (points_W - b)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T))) or 1.0])
    R = Vt.T @ D @ U.T
    return SE3(R, b - R @ a)


@dataclass(frozen=True)
class WorldInfo:
    """Names → MuJoCo ids of the built world.

    Attributes:
        object_body_id: body id per object id.
        object_geom_ids: geom ids per object id (all pieces of a cut box).
        object_qposadr: qpos address of the object's free joint (None when fixed).
        object_dofadr: dof address of the object's free joint (None when fixed).
        robot: robot ids (None when built without the robot).
        floor_geom_id: the floor plane.
        cameras: camera names.
        buttons: spring-loaded buttons by ``<object>.<affordance>``.
        latches: latching slots by ``<object>.<affordance>``.
        cloths: cloth objects (a flex, no body of their own) by object id.
    """

    object_body_id: dict[str, int]
    object_geom_ids: dict[str, tuple[int, ...]]
    object_qposadr: dict[str, int | None]
    object_dofadr: dict[str, int | None]
    robot: RobotIds | None
    floor_geom_id: int
    cameras: tuple[str, ...] = field(default=CAMERAS)
    buttons: dict[str, ButtonIds] = field(default_factory=dict)
    latches: dict[str, LatchIds] = field(default_factory=dict)
    cloths: dict[str, ClothIds] = field(default_factory=dict)


#: a free part's inertia about each of its body axes is floored at this fraction of its largest
#: principal inertia, with armature (:func:`floor_spin_inertia`)
MIN_INERTIA_RATIO = 0.25


def _look_at_quat(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    z = pos - target
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return matrix_to_quat_wxyz(np.column_stack([x, np.cross(z, x), z]))


def _set_options(spec: mujoco.MjSpec) -> None:
    opt = spec.option
    opt.timestep = 0.001
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = 10.0
    opt.iterations = 50
    opt.tolerance = 1e-8
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def _tight(geom: Any, friction: tuple[float, float, float] = OBJECT_FRICTION) -> None:
    geom.solref = list(TIGHT_SOLREF)
    geom.solimp = list(TIGHT_SOLIMP)
    geom.friction = list(friction)
    geom.condim = 3
    geom.priority = 0
    geom.contype = 1
    geom.conaffinity = WORLD_CONAFFINITY


def _pose(d: Mapping[str, Any], where: str) -> SE3:
    try:
        return SE3.from_pos_quat(d["pos"], d["quat_wxyz"])
    except (KeyError, TypeError, ValueError) as e:
        raise SceneError(
            f"{where}: expected a pose {{'pos': [x, y, z], 'quat_wxyz': [...]}}"
        ) from e


def _solid_inertia(geom: Mapping[str, Any], mass: float) -> np.ndarray:
    kind = geom["type"]
    if kind == "box":
        x, y, z = (float(v) for v in geom["size"])
        return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    if kind == "cylinder":
        r, h = float(geom["radius"]), float(geom["height"])
        ixx = mass * (3 * r * r + h * h) / 12.0
        return np.array([ixx, ixx, mass * r * r / 2.0])
    if kind == "sphere":
        return np.full(3, 0.4 * mass * float(geom["radius"]) ** 2)
    return np.full(3, mass * 1e-4)  # mesh: overwritten by MuJoCo's mesh inertia below


def _cavity_region(size: np.ndarray, T_O_A: SE3, where: str) -> Region:
    R = T_O_A.rotation
    if not np.allclose(np.abs(R), np.round(np.abs(R)), atol=1e-6):
        raise SceneError(f"{where}: a cavity's axes must be aligned with the box's axes")
    h_A = np.abs(R.T) @ (size / 2.0)
    c_A = R.T @ (-T_O_A.translation)
    lo, hi = c_A - h_A, c_A + h_A
    if abs(lo[2]) > 1e-6:
        raise SceneError(
            f"{where}: the cavity mouth must lie on a face of the box with z pointing into it "
            f"(the face is {lo[2]:+.6f} m from the mouth along the cavity z)"
        )
    return Region(lo[0], hi[0], lo[1], hi[1], hi[2])


def _add_pieces(
    body: Any, oid: str, pieces: list[BoxPiece], T_O_A: SE3, rgba: list[float], first: int = 0
):
    geoms = []
    for i, p in enumerate(pieces, start=first):
        T = T_O_A @ p.T_A_box
        g = body.add_geom(
            name=f"{oid}/piece{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(p.half_size_m),
            pos=list(T.translation),
            quat=list(T.quat_wxyz),
            rgba=rgba,
        )
        geoms.append(g)
    return geoms


def _add_latch(spec: mujoco.MjSpec, body: Any, oid: str, aff: Mapping[str, Any], where: str):
    """A latching slot's seat and latches in ``body`` (see :class:`LatchIds`)."""
    try:
        lt = aff["latch"]
        F, travel = float(lt["force_n"]), float(lt["travel"])
        tab_h, reach = float(lt["tab_height"]), float(lt["tab_reach"])
        w, length, depth = float(aff["width"]), float(aff["length"]), float(aff["depth"])
    except (KeyError, TypeError, ValueError) as e:
        raise SceneError(
            f"{where}: a latching slot needs width, length, depth and latch "
            "{force_n, travel, tab_height, tab_reach}"
        ) from e  # fmt: skip
    T_O_A = _pose(aff.get("pose", {}), f"{where}.pose")
    name = f"{oid}/{aff['id']}"
    # the seat: a plate on the slot's floor, on a slide along the slot's z, its spring
    # preloaded to the seating force against the joint's rest stop
    seat = body.add_body(name=f"{name}/seat", pos=list(T_O_A.translation),
                         quat=list(T_O_A.quat_wxyz))  # fmt: skip
    m = LATCH_SEAT_MASS_KG
    seat.mass, seat.ipos, seat.explicitinertial = m, [0, 0, depth - travel], True
    seat.inertia = [m * 1e-4] * 3
    js = seat.add_joint(name=f"{name}/seat", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    js.range, js.limited = [0.0, travel], mujoco.mjtLimited.mjLIMITED_TRUE
    k = LATCH_SPRING_RISE * F / travel
    m_eff = max(m, k * (spec.option.timestep / BUTTON_MAX_OMEGA_DT) ** 2)
    js.armature = m_eff - m
    js.stiffness = [k, 0.0, 0.0]
    js.springref = -F / k
    js.damping = [2.0 * math.sqrt(k * m_eff), 0.0, 0.0]
    js.solref_limit, js.solimp_limit = list(TIGHT_SOLREF), list(TIGHT_SOLIMP)
    g = seat.add_geom(name=f"{name}/seat", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[w / 2 - 1e-4, length / 2 - 1e-4, LATCH_SEAT_T_M / 2],
                      pos=[0, 0, depth - travel + LATCH_SEAT_T_M / 2],
                      rgba=[0.2, 0.5, 0.2, 1.0])  # fmt: skip
    _tight(g)
    spec.add_exclude(name=f"{name}/seat/housing", bodyname1=oid, bodyname2=f"{name}/seat")
    # the latches: arms on hinges along the slot's x beyond its ends, built open (turned out
    # by LATCH_OPEN_DEG); the seat's stroke turns them shut (an equality of the two joints)
    gap = LATCH_GAP_M + float(aff.get("chamfer") or 0.0)
    half_x = max(w / 2, 0.002) + 0.001
    lift = tab_h - LATCH_HINGE_LIFT_M  # the tab's centre above the hinge
    height = lift + LATCH_TAB_T_M / 2 + 0.0005
    open_rad = math.radians(LATCH_OPEN_DEG)
    for s, tag in ((1.0, "+"), (-1.0, "-")):
        hinge_A = np.array([0.0, s * (length / 2 + gap), -LATCH_HINGE_LIFT_M])
        th = s * open_rad  # turned out: the arm's top leans away from the slot
        R_open = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)],
                           [0, math.sin(th), math.cos(th)]])  # fmt: skip
        T = T_O_A @ SE3(R_open, hinge_A)
        lb = body.add_body(name=f"{name}/latch{tag}", pos=list(T.translation),
                           quat=list(T.quat_wxyz))  # fmt: skip
        ma = LATCH_ARM_MASS_KG
        lb.mass, lb.ipos, lb.explicitinertial = ma, [0, s * LATCH_ARM_T_M / 2, -height / 2], True
        lb.inertia = [ma * height * height / 3] * 3
        jh = lb.add_joint(name=f"{name}/latch{tag}", type=mujoco.mjtJoint.mjJNT_HINGE,
                          axis=[1, 0, 0])  # fmt: skip
        jh.range = sorted([0.0, -th])
        jh.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        jh.solref_limit, jh.solimp_limit = list(TIGHT_SOLREF), list(TIGHT_SOLIMP)
        jh.damping = [0.001, 0.0, 0.0]
        arm = lb.add_geom(name=f"{name}/latch{tag}/arm", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[half_x, LATCH_ARM_T_M / 2, height / 2],
                          pos=[0, s * LATCH_ARM_T_M / 2, -height / 2],
                          rgba=[0.9, 0.9, 0.85, 1.0])  # fmt: skip
        tab_len = gap + reach
        tab = lb.add_geom(name=f"{name}/latch{tag}/tab", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[half_x, tab_len / 2, LATCH_TAB_T_M / 2],
                          pos=[0, -s * tab_len / 2, -lift],
                          rgba=[0.9, 0.9, 0.85, 1.0])  # fmt: skip
        _tight(arm)
        _tight(tab)
        spec.add_exclude(name=f"{name}/latch{tag}/housing", bodyname1=oid,
                         bodyname2=f"{name}/latch{tag}")  # fmt: skip
        spec.add_exclude(name=f"{name}/latch{tag}/seat", bodyname1=f"{name}/seat",
                         bodyname2=f"{name}/latch{tag}")  # fmt: skip
        eq = spec.add_equality(name=f"{name}/latch{tag}/linkage")
        eq.type = mujoco.mjtEq.mjEQ_JOINT
        eq.objtype = mujoco.mjtObj.mjOBJ_JOINT
        eq.name1, eq.name2 = f"{name}/latch{tag}", f"{name}/seat"
        eq.data = [0.0, -th / travel, 0.0, 0.0, 0.0] + [0.0] * (len(eq.data) - 5)
        eq.solref, eq.solimp = list(TIGHT_SOLREF), list(TIGHT_SOLIMP)


def _latching_slots(obj: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    return [a for a in obj.get("affordances", []) if a.get("type") == "slot" and a.get("latch")]


def _cavity_extent(aff: Mapping[str, Any], awhere: str) -> CavityExtent:
    try:
        return cavity_extent(
            str(aff["type"]),
            _pose(aff.get("pose", {}), f"{awhere}.pose"),
            float(aff["depth"]),
            float(aff.get("chamfer") or 0.0),
            aff.get("diameter"),
            aff.get("width"),
            aff.get("length"),
            latched=bool(aff.get("latch")),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise SceneError(f"{awhere}: {e}") from e


def key_pieces(aff: Mapping[str, Any]) -> list[BoxPiece]:
    """The key tabs of a socket (cavity frame A): each a block standing on the floor of the
    pocket against one of its walls, ``protrusion`` into it, ``width`` along the wall."""
    sx, sy = float(aff["width"]) / 2, float(aff["length"]) / 2
    depth = float(aff["depth"])
    out = []
    for k in aff.get("keys") or []:
        side, off = str(k["side"]), float(k.get("offset") or 0.0)
        w, p = float(k["width"]) / 2, float(k["protrusion"])
        sign = 1.0 if side[0] == "+" else -1.0
        wall = sx if side[1] == "x" else sy
        # the tab reaches WALL_M into the wall it stands on (one body: pieces overlap)
        a, b = sign * (wall - p), sign * (wall + WALL_M)
        n0, n1 = min(a, b), max(a, b)
        if side[1] == "x":
            lo, hi = (n0, off - w), (n1, off + w)
        else:
            lo, hi = (off - w, n0), (off + w, n1)
        half = 0.5 * np.array([hi[0] - lo[0], hi[1] - lo[1], depth])
        T = SE3.from_translation([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, depth / 2])
        out.append(BoxPiece(half, T))
    return out


def _add_cut_box(
    body: Any,
    oid: str,
    size: np.ndarray,
    cavities: list[Mapping[str, Any]],
    where: str,
    rgba: list[float],
) -> list[Any]:
    """A box with its cavities cut, each in its own block of the box (:func:`partition_box`),
    the rest of the box solid."""
    wheres = [f"{where}.affordances[{a.get('id')!r}]" for a in cavities]
    extents = [_cavity_extent(a, w) for a, w in zip(cavities, wheres, strict=True)]
    try:
        cells = partition_box(size, extents)
    except ValueError as e:
        ids = [a.get("id") for a in cavities]
        raise SceneError(f"{where}: cavities {ids}: {e}") from e
    geoms: list[Any] = []
    n = 0
    for cell in cells:
        centre, cell_size = (cell.lo + cell.hi) / 2, cell.hi - cell.lo
        if cell.cavity is None:
            g = body.add_geom(name=f"{oid}/piece{n}", type=mujoco.mjtGeom.mjGEOM_BOX,
                              size=list(cell_size / 2), pos=list(centre), rgba=rgba)  # fmt: skip
            geoms.append(g)
            n += 1
            continue
        aff, awhere, ext = cavities[cell.cavity], wheres[cell.cavity], extents[cell.cavity]
        T_C_A = SE3.from_translation(-centre) @ ext.T_O_A
        region = _cavity_region(cell_size, T_C_A, awhere)
        try:
            if aff["type"] == "bore":
                pieces = bore_pieces(float(aff["diameter"]), float(aff["depth"]),
                                     float(aff.get("chamfer") or 0.0), region)  # fmt: skip
            else:
                pieces = slot_pieces(float(aff["width"]), float(aff["length"]),
                                     ext.depth_m, region,
                                     float(aff.get("chamfer") or 0.0))  # fmt: skip
                pieces += key_pieces(aff)
        except (KeyError, TypeError, ValueError) as e:
            raise SceneError(f"{awhere}: {e}") from e
        new = _add_pieces(body, oid, pieces, ext.T_O_A, rgba, first=n)
        geoms += new
        n += len(new)
    return geoms


def _spring_buttons(obj: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    return [
        a
        for a in obj.get("affordances", [])
        if a.get("type") == "button" and a.get("travel") is not None
    ]


def _add_button(
    spec: mujoco.MjSpec, body: Any, oid: str, aff: Mapping[str, Any], where: str
) -> None:
    """A spring-loaded push button in ``body``: cap on a slide joint along the affordance z."""
    try:
        travel = float(aff["travel"])
        k = float(aff["stiffness"])
        radius = 0.5 * float(aff["diameter"])
    except (KeyError, TypeError, ValueError) as e:
        raise SceneError(
            f"{where}: a spring-loaded button needs travel, stiffness and diameter"
        ) from e
    if not (travel > 0 and k > 0 and radius > 0):
        raise SceneError(f"{where}: travel, stiffness and diameter must be > 0")
    T_O_A = _pose(aff.get("pose", {}), f"{where}.pose")
    name = f"{oid}/{aff['id']}"
    cap = body.add_body(name=name, pos=list(T_O_A.translation), quat=list(T_O_A.quat_wxyz))
    m = BUTTON_CAP_MASS_KG
    half = 0.5 * (travel + BUTTON_CAP_SKIRT_M)
    cap.mass = m
    cap.ipos = [0.0, 0.0, half]
    ixx = m * (3 * radius * radius + 4 * half * half) / 12.0
    cap.inertia = [ixx, ixx, m * radius * radius / 2.0]
    cap.explicitinertial = True
    joint = cap.add_joint(name=f"{name}/travel", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    joint.range = [0.0, travel]
    joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    # the moving mass along the joint: the cap, plus armature for a stiff spring
    m_eff = max(m, k * (spec.option.timestep / BUTTON_MAX_OMEGA_DT) ** 2)
    joint.armature = m_eff - m
    joint.stiffness = [k, 0.0, 0.0]
    joint.springref = 0.0
    joint.damping = [2.0 * math.sqrt(k * m_eff), 0.0, 0.0]  # critical for the moving mass
    joint.solref_limit = list(TIGHT_SOLREF)
    joint.solimp_limit = list(TIGHT_SOLIMP)
    # the cap's top face is the affordance origin; the cap extends into the housing (+z)
    g = cap.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[radius, half],
                     pos=[0.0, 0.0, half], rgba=[0.8, 0.15, 0.1, 1.0])  # fmt: skip
    _tight(g)
    spec.add_exclude(name=f"{name}/housing", bodyname1=oid, bodyname2=name)


def _add_cloth(
    spec: mujoco.MjSpec, oid: str, geom: Mapping[str, Any], mass: float, T_W_O: SE3, where: str
) -> None:
    """A cloth as a MuJoCo ``flexcomp`` grid in the object's x-y plane (2-D flex, one 3-DOF
    body per vertex, inextensible edges, no self-collision), attached under ``<oid>/``."""
    try:
        lx, ly = (float(v) for v in geom["size"])
        t = float(geom["thickness"])
        pitch = float(geom.get("spacing", 0.01))
    except (KeyError, TypeError, ValueError):
        raise SceneError(f"{where}.geometry: a cloth needs size [x, y] and thickness") from None
    nx, ny = grid_counts((lx, ly), pitch)
    p, q = T_W_O.translation, T_W_O.quat_wxyz
    fr = " ".join(f"{v:g}" for v in OBJECT_FRICTION)
    xml = f"""<mujoco><worldbody>
  <flexcomp name="flex" type="grid" dim="2" count="{nx} {ny} 1"
      spacing="{lx / (nx - 1):.9g} {ly / (ny - 1):.9g} {pitch:.9g}" radius="{t / 2:.9g}"
      pos="{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" quat="{q[0]:.9g} {q[1]:.9g} {q[2]:.9g} {q[3]:.9g}"
      mass="{mass:.9g}" rgba="0.25 0.45 0.75 1">
    <contact condim="3" selfcollide="none" friction="{fr}" contype="1"
        conaffinity="{CLOTH_CONAFFINITY}" solref="{CLOTH_SOLREF[0]:g} {CLOTH_SOLREF[1]:g}"/>
    <edge equality="true" damping="{CLOTH_EDGE_DAMPING:g}"/>
  </flexcomp>
</worldbody></mujoco>"""
    spec.attach(mujoco.MjSpec.from_string(xml), prefix=f"{oid}/", frame=spec.worldbody.add_frame())


def _add_object(spec: mujoco.MjSpec, obj: Mapping[str, Any], idx: int, base_dir: Path) -> None:
    oid = str(obj.get("id", f"object{idx}"))
    where = f"scene.objects[{idx}] ({oid!r})"
    T_W_O = _pose(obj.get("pose", {}), f"{where}.pose")
    geom = obj.get("geometry") or {}
    kind = geom.get("type")
    if kind not in GEOMETRY_TYPES:
        raise SceneError(f"{where}.geometry.type: got {kind!r}, expected one of {GEOMETRY_TYPES}")
    mass = float(obj.get("mass", 0.1))
    if mass <= 0:
        raise SceneError(f"{where}.mass: must be > 0, got {mass}")
    fixed = bool(obj.get("fixed", False))
    if kind == "cloth":
        if fixed:
            raise SceneError(f"{where}: a cloth cannot be fixed")
        _add_cloth(spec, oid, geom, mass, T_W_O, where)
        return
    body = spec.worldbody.add_body(
        name=oid, pos=list(T_W_O.translation), quat=list(T_W_O.quat_wxyz)
    )
    if not fixed:
        body.add_freejoint(name=f"{oid}/free")
    rgba = [0.55, 0.55, 0.6, 1.0] if fixed else [0.85, 0.55, 0.2, 1.0]
    cavities = [a for a in obj.get("affordances", []) if a.get("type") in CAVITY_TYPES]
    geoms: list[Any] = []
    if kind == "box":
        size = np.asarray(geom["size"], dtype=float)
        if cavities:
            geoms = _add_cut_box(body, oid, size, cavities, where, rgba)
        else:
            geoms = [body.add_geom(name=oid, type=mujoco.mjtGeom.mjGEOM_BOX,
                                   size=list(size / 2), rgba=rgba)]  # fmt: skip
    elif kind == "cylinder":
        size = [float(geom["radius"]), float(geom["height"]) / 2]
        geoms = [body.add_geom(name=oid, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=size, rgba=rgba)]
    elif kind == "sphere":
        size = [float(geom["radius"]), 0, 0]
        geoms = [body.add_geom(name=oid, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=size, rgba=rgba)]
    else:  # mesh: a compiled plan carries its vertices; a path is read only without them
        scale = np.broadcast_to(np.asarray(geom.get("scale", 1.0), dtype=float), (3,))
        if "vertices" in geom:
            vert = np.asarray(geom["vertices"], dtype=float).reshape(-1)
            spec.add_mesh(name=f"{oid}/mesh", uservert=vert.tolist(), scale=list(scale))
        else:
            path = Path(str(geom.get("path", "")))
            path = path if path.is_absolute() else base_dir / path
            if not path.is_file():
                raise SceneError(f"{where}.geometry.path: mesh file {path} does not exist")
            spec.add_mesh(name=f"{oid}/mesh", file=str(path.resolve()), scale=list(scale))
        geoms = [body.add_geom(name=oid, type=mujoco.mjtGeom.mjGEOM_MESH,
                               meshname=f"{oid}/mesh", rgba=rgba)]  # fmt: skip
    for g in geoms:
        _tight(g)
    if kind == "mesh":
        geoms[0].mass = mass  # MuJoCo computes the convex hull's inertia for this mass
    else:
        body.mass = mass
        body.inertia = list(_solid_inertia(geom, mass))
        body.ipos = [0.0, 0.0, 0.0]
        body.explicitinertial = True
    for aff in _spring_buttons(obj):
        _add_button(spec, body, oid, aff, f"{where}.affordances[{aff.get('id')!r}]")
    for aff in _latching_slots(obj):
        if kind != "box":
            raise SceneError(f"{where}: a latching slot is cut into a box")
        _add_latch(spec, body, oid, aff, f"{where}.affordances[{aff.get('id')!r}]")


def default_focus_W(scene: Mapping[str, Any]) -> np.ndarray:
    """The close-up camera's focus without a plan to say where the task happens: the mean
    position of the fixed objects (else of all objects; else in front of the robot)."""
    objects = list(scene.get("objects", []))
    fixed = [o for o in objects if o.get("fixed")] or objects
    pts = [o.get("pose", {}).get("pos") for o in fixed]
    pts = [p for p in pts if p is not None and len(p) == 3]
    return np.mean(np.asarray(pts, dtype=float), axis=0) if pts else np.array([0.5, 0.0, 0.05])


def _add_cameras(wb: Any, focus_W: np.ndarray) -> None:
    """The named cameras (visual only: a camera takes no part in the physics)."""
    overview = np.asarray(OVERVIEW_TARGET_W)
    aims = (
        ("overview", np.array([1.35, -0.95, 0.8]), overview, 45.0),
        ("side", np.array([0.5, -1.1, 0.5]), np.array([0.5, 0.0, 0.15]), 45.0),
        ("closeup", focus_W + np.asarray(CLOSEUP_OFFSET_W), focus_W, 40.0),
    )
    for name, pos, target, fovy in aims:
        wb.add_camera(name=name, pos=list(pos), quat=list(_look_at_quat(pos, target)), fovy=fovy)


def build_spec(
    scene: Mapping[str, Any],
    base_dir: str | Path = ".",
    include_robot: bool = True,
    camera_focus_W: Any | None = None,
) -> mujoco.MjSpec:
    """The world as an (uncompiled) ``MjSpec``, for callers that add to it before compiling.

    ``camera_focus_W`` is the point (world frame, m) the ``closeup`` camera looks at, e.g.
    the origin of the plan's main task frame (default: :func:`default_focus_W`)."""
    spec = mujoco.MjSpec.from_file(str(panda_asset_path())) if include_robot else mujoco.MjSpec()
    spec.modelname = "costream_world"
    spec.compiler.degree = False  # joint ranges below are in radians (as the robot file's)
    _set_options(spec)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    wb = spec.worldbody
    floor = wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1],
                        rgba=[0.8, 0.8, 0.78, 1])  # fmt: skip
    _tight(floor, FLOOR_FRICTION)
    wb.add_light(name="sun", pos=[0.5, 0.0, 2.5], dir=[0.0, 0.0, -1.0],
                 type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.8, 0.8, 0.8])  # fmt: skip
    sky = spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, width=64,
                           height=64, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                           rgb1=[0.62, 0.7, 0.8], rgb2=[0.12, 0.14, 0.18])  # fmt: skip
    del sky  # visual only: the background of camera images
    focus = default_focus_W(scene) if camera_focus_W is None else camera_focus_W
    _add_cameras(wb, np.asarray(focus, dtype=float).reshape(3))
    objects = scene.get("objects", [])
    ids = [str(o.get("id")) for o in objects]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise SceneError(f"scene.objects: duplicate object ids {dup}")
    for i, obj in enumerate(objects):
        _add_object(spec, obj, i, Path(base_dir))
    return spec


def world_info(model: mujoco.MjModel, scene: Mapping[str, Any]) -> WorldInfo:
    """Look up the ids of a world compiled from :func:`build_spec`."""

    def oid(kind: mujoco.mjtObj, name: str) -> int:
        return mujoco.mj_name2id(model, kind, name)

    body_ids, geom_ids, qadr, dadr = {}, {}, {}, {}
    buttons: dict[str, ButtonIds] = {}
    latches: dict[str, LatchIds] = {}
    cloths: dict[str, ClothIds] = {}
    for obj in scene.get("objects", []):
        name = str(obj["id"])
        if (obj.get("geometry") or {}).get("type") == "cloth":
            cloths[name] = _cloth_ids(model, name, _pose(obj.get("pose", {}), name))
            continue
        b = oid(mujoco.mjtObj.mjOBJ_BODY, name)
        body_ids[name] = b
        geom_ids[name] = tuple(int(g) for g in np.flatnonzero(model.geom_bodyid == b))
        j = oid(mujoco.mjtObj.mjOBJ_JOINT, f"{name}/free")
        qadr[name] = int(model.jnt_qposadr[j]) if j >= 0 else None
        dadr[name] = int(model.jnt_dofadr[j]) if j >= 0 else None
        for aff in _spring_buttons(obj):
            cap = oid(mujoco.mjtObj.mjOBJ_BODY, f"{name}/{aff['id']}")
            jb = oid(mujoco.mjtObj.mjOBJ_JOINT, f"{name}/{aff['id']}/travel")
            buttons[f"{name}.{aff['id']}"] = ButtonIds(
                body_id=cap,
                geom_ids=tuple(int(g) for g in np.flatnonzero(model.geom_bodyid == cap)),
                joint_id=jb,
                qposadr=int(model.jnt_qposadr[jb]),
                travel_m=float(aff["travel"]),
            )
        for aff in _latching_slots(obj):
            ref = f"{name}/{aff['id']}"
            js = oid(mujoco.mjtObj.mjOBJ_JOINT, f"{ref}/seat")
            hinges = [oid(mujoco.mjtObj.mjOBJ_JOINT, f"{ref}/latch{t}") for t in "+-"]
            parts = [
                oid(mujoco.mjtObj.mjOBJ_BODY, f"{ref}/{p}") for p in ("seat", "latch+", "latch-")
            ]
            open_rad = math.radians(LATCH_OPEN_DEG)
            latches[f"{name}.{aff['id']}"] = LatchIds(
                seat_joint_id=js,
                seat_qposadr=int(model.jnt_qposadr[js]),
                travel_m=float(aff["latch"]["travel"]),
                hinge_qposadr=(
                    int(model.jnt_qposadr[hinges[0]]),
                    int(model.jnt_qposadr[hinges[1]]),
                ),
                closed_rad=(-open_rad, open_rad),
                geom_ids=tuple(int(g) for g in np.flatnonzero(np.isin(model.geom_bodyid, parts))),
            )
    robot = None
    if oid(mujoco.mjtObj.mjOBJ_JOINT, ARM_JOINT_NAMES[0]) >= 0:
        arm_j = [oid(mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINT_NAMES]
        fin_j = [oid(mujoco.mjtObj.mjOBJ_JOINT, n) for n in FINGER_JOINT_NAMES]
        robot = RobotIds(
            arm_qposadr=model.jnt_qposadr[arm_j].copy(),
            arm_dofadr=model.jnt_dofadr[arm_j].copy(),
            arm_actuator_ids=np.array(
                [oid(mujoco.mjtObj.mjOBJ_ACTUATOR, f"panda_motor{i}") for i in range(1, 8)]
            ),
            finger_qposadr=model.jnt_qposadr[fin_j].copy(),
            finger_dofadr=model.jnt_dofadr[fin_j].copy(),
            gripper_actuator_id=oid(mujoco.mjtObj.mjOBJ_ACTUATOR, "panda_gripper"),
            tcp_site_id=oid(mujoco.mjtObj.mjOBJ_SITE, "tcp"),
            flange_site_id=oid(mujoco.mjtObj.mjOBJ_SITE, "flange"),
            gelsight_site_id=oid(mujoco.mjtObj.mjOBJ_SITE, "gelsight_pad"),
            pad_geom_ids=tuple(oid(mujoco.mjtObj.mjOBJ_GEOM, n) for n in PAD_GEOMS),
            finger_body_ids=tuple(
                oid(mujoco.mjtObj.mjOBJ_BODY, n) for n in ("panda_leftfinger", "panda_rightfinger")
            ),
        )
    return WorldInfo(
        object_body_id=body_ids,
        object_geom_ids=geom_ids,
        object_qposadr=qadr,
        object_dofadr=dadr,
        robot=robot,
        floor_geom_id=oid(mujoco.mjtObj.mjOBJ_GEOM, "floor"),
        buttons=buttons,
        latches=latches,
        cloths=cloths,
    )


def _cloth_ids(model: mujoco.MjModel, name: str, T_W_O: SE3) -> ClothIds:
    f = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, f"{name}/flex")
    adr, n = int(model.flex_vertadr[f]), int(model.flex_vertnum[f])
    bodies = model.flex_vertbodyid[adr : adr + n].copy()
    # the vertex bodies are the world's children, placed where the grid was laid flat
    rest_W = model.body_pos[bodies]
    return ClothIds(f, adr, n, bodies, (rest_W - T_W_O.translation) @ T_W_O.rotation)


def build_world(
    scene: Mapping[str, Any],
    base_dir: str | Path = ".",
    include_robot: bool = True,
    camera_focus_W: Any | None = None,
) -> tuple[mujoco.MjModel, WorldInfo]:
    """Compile the world of a Scene Summary.

    Args:
        scene: the plan's ``scene`` dict (``objects`` and ``robot``).
        base_dir: folder that relative mesh paths are resolved against (the plan's folder).
        include_robot: False builds the objects alone (for contact tests).
        camera_focus_W: the point the ``closeup`` camera looks at (visual only).

    Returns:
        The compiled model and the ids of its objects and robot parts.

    Raises:
        SceneError: on an object that cannot be built (the message names it).
    """
    spec = build_spec(scene, base_dir, include_robot, camera_focus_W)
    model = spec.compile()
    info = world_info(model, scene)
    floor_spin_inertia(model, info)
    return model, info


def floor_spin_inertia(model: mujoco.MjModel, info: WorldInfo) -> None:
    """Give each free part's rotational degrees of freedom the armature that lifts its
    inertia about every body axis to :data:`MIN_INERTIA_RATIO` of its largest principal
    inertia (a numerical floor; nothing on its translation), then recompute the model's
    constants (``mj_setConst``) from the new mass matrix.

    A slender part's spin about its own axis is tiny beside its tumbling inertia (the 10 mm
    square peg: 8.3e-7 against 2.1e-5 kg m²). MuJoCo scales a contact's regularisation by
    the body's inverse inertia measured at compile time (``body_invweight0``), so a tiny
    axis makes every contact of that part soft: the released square peg, dropping 10 mm
    down its 0.4 mm-clearance hole, sank 1.2 mm into the walls, spun up 0.7 -> 50 -> 6000
    rad/s in 50 ms and the integration diverged (5 of 20 perturbed trials). Floored at a
    quarter, those five ran stable; the same armature without the recomputed constants
    did not help. The floor leaves the axes at or above it untouched (the peg's tilt and
    the drill bit's turn about the pad normal keep their true inertia); a part whose
    principal axes are not its body axes gets it on its body axes' diagonal entries.
    """
    floored = False
    for oid, dof in info.object_dofadr.items():
        if dof is None:
            continue
        b = info.object_body_id[oid]
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, model.body_iquat[b])
        R = R.reshape(3, 3)
        I = model.body_inertia[b]
        diag = np.einsum("ij,j,ij->i", R, I, R)  # the inertia tensor's body-axis diagonal
        arm = np.maximum(0.0, MIN_INERTIA_RATIO * float(I.max()) - diag)
        model.dof_armature[dof + 3 : dof + 6] = arm
        floored |= bool(arm.any())
    if floored:  # (no compact part changes the constants)
        mujoco.mj_setConst(model, mujoco.MjData(model))
