"""One trial's true world and what simulated perception reports of it.

From the Scene Summary as written (the nominal belief, every pose ``{pos, quat_wxyz}`` as in a
plan's ``scene``) and the evaluation profile's ``placement`` and ``perception`` blocks:

- a fixture (``fixed: true``) lies within its calibration tolerance: its pose perturbed with
  the noise its ``geometry_source`` states, truncated at ``fixture_sigma_clip`` sigma;
- a movable object ``in`` another object (a predicate) moves rigidly with its container and
  sits within the seat's play (``placement.contained``: lateral, yaw about the world z),
  as far as the seat lets it (:func:`seat_yaw`): a round part in a round seat turns freely,
  a box in a slot only by the play its clearance leaves, in any of the turns the slot
  cannot tell apart (a square peg in a square socket: k x 90 deg);
- any other movable object rests on the table, placed anew within ``placement.table``
  (x, y uniform within +-xy_m, yaw about the table normal within +-yaw_deg);
- perception reports every object's true pose perturbed with the noise its
  ``geometry_source`` states (``pose_sigma_m`` per axis, ``pose_sigma_deg`` about a random
  axis, as :class:`~costream_runtime.sim.perception.SimPerception`), truncated at
  ``perception.sigma_clip`` sigma.

The drawn offsets (truth minus belief, perceived minus truth) are returned for the record.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.sim.perception import pose_error
from costream_runtime.success import yaw_symmetry_deg


def _rz(deg: float) -> SE3:
    return SE3.from_rpy_deg([0.0, 0.0, 0.0], [0.0, 0.0, deg])


def _offset(T_belief: SE3, T_true: SE3) -> dict[str, Any]:
    d = T_belief.inverse() @ T_true
    R = d.rotation
    return {
        "dxyz_m": (T_true.translation - T_belief.translation).round(6).tolist(),
        "angle_deg": round(math.degrees(d.distance(SE3.identity())[1]), 4),
        "yaw_deg": round(math.degrees(math.atan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1])), 4),
    }


def _footprint(o: dict[str, Any]) -> tuple[float, float, bool] | None:
    """``(a, b, round)``: the part's extent along its x and y, and whether it is round
    about its z (None for geometry whose footprint is not modelled here, e.g. a mesh)."""
    g = o.get("geometry", {})
    if g.get("type") == "box":
        return float(g["size"][0]), float(g["size"][1]), False
    if g.get("type") == "cylinder":
        d = 2.0 * float(g["radius"])
        return d, d, True
    return None


def _seat(container: dict[str, Any], T_c: SE3, T_part: SE3) -> dict[str, Any] | None:
    """The container's cavity (bore or slot) nearest the part, or None."""
    cav = [a for a in container.get("affordances", []) if "diameter" in a or "width" in a]
    if not cav:
        return None

    def dist(a: dict[str, Any]) -> float:
        p = (T_c @ SE3.from_dict(a["pose"])).translation
        return float(np.linalg.norm(p - T_part.translation))

    return min(cav, key=dist)


def _clearance_m(part: dict[str, Any], seat: dict[str, Any] | None) -> float:
    """How far the part's centre may sit off its seat's axis along either seat axis (the
    smaller; infinite where the part or the seat is not modelled here)."""
    fp = _footprint(part)
    if fp is None or seat is None:
        return math.inf
    a, b, _ = fp
    if seat.get("diameter") is not None:
        return max(0.0, (float(seat["diameter"]) - max(a, b)) / 2.0)
    if seat.get("width") is None:
        return math.inf
    W, L = float(seat["width"]), float(seat.get("length", seat["width"]))
    fit = min(W - a, L - b) if a <= W and b <= L else min(W - b, L - a)
    return max(0.0, fit / 2.0)


def _fits(a: float, b: float, W: float, L: float, th: float, dx: float, dy: float) -> bool:
    c, s = abs(math.cos(th)), abs(math.sin(th))
    return a * c + b * s <= W - 2 * abs(dx) and a * s + b * c <= L - 2 * abs(dy)


def seat_yaw(
    rng: np.random.Generator,
    part: dict[str, Any],
    seat: dict[str, Any] | None,
    yaw_deg: float,
    dx: float,
    dy: float,
) -> float:
    """A yaw (deg, about the seat axis, from the belief) the part can have in its seat.

    A round part, a round seat (a box turns in a bore if it is in it at all), or a part or
    seat this cannot model: uniform within ``+-yaw_deg``. A box in a slot: one of the turns
    the slot maps onto itself (90 deg when the part or the slot is square, else 180; a
    keyed socket's keys count, so a socket keyed on one side takes none but 360) plus
    a uniform play within what the clearance leaves at the drawn lateral offset
    ``(dx, dy)`` (bisection on the rectangle-in-rectangle fit), at most ``yaw_deg``.
    """
    fp = _footprint(part)
    if fp is None or seat is None or fp[2] or "width" not in seat:
        return float(rng.uniform(-yaw_deg, yaw_deg))
    a, b, _ = fp
    W, L = float(seat["width"]), float(seat.get("length", seat["width"]))
    if seat.get("keys"):  # a keyed socket takes its part back only at its own turns
        sym = float(yaw_symmetry_deg(seat) or 360.0)
    else:
        sym = 90.0 if math.isclose(a, b) else float(yaw_symmetry_deg(seat) or 360.0)
    turns = round(360.0 / sym)
    k = int(rng.integers(turns))
    if not _fits(a, b, W, L, 0.0, dx, dy):
        a, b = b, a  # the belief holds it across the slot's other way (then turned by 90)
    # the fit test is monotonic in the turn only up to 45 deg (a square fits again at 90)
    lo, hi = 0.0, math.radians(min(yaw_deg, sym / 2.0, 45.0))
    if _fits(a, b, W, L, hi, dx, dy):  # the fit is even in the angle
        lo = hi
    for _ in range(40 if lo < hi else 0):
        mid = 0.5 * (lo + hi)
        if _fits(a, b, W, L, mid, dx, dy):
            lo = mid
        else:
            hi = mid
    return k * sym + math.degrees(float(rng.uniform(-lo, lo)))


def draw_world(
    rng: np.random.Generator, scene: dict[str, Any], profile: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, SE3], dict[str, Any]]:
    """Draw the true world of one trial.

    Args:
        rng: the trial's generator.
        scene: the believed Scene Summary (plan form: poses ``{pos, quat_wxyz}``).
        profile: the evaluation profile.

    Returns:
        ``(true_scene, perceived_poses, record)``: the scene the simulated world is built
        from, the pose perception reports per object id, and the drawn offsets per object.
    """
    pl, clip = profile["placement"], float(profile["perception"]["sigma_clip"])
    objs = {o["id"]: o for o in scene["objects"]}
    belief = {i: SE3.from_dict(o["pose"]) for i, o in objs.items()}
    container = {
        p["args"][0]: p["args"][1]
        for p in scene.get("predicates", [])
        if p.get("relation") == "in" and len(p.get("args", [])) == 2
    }
    truth: dict[str, SE3] = {}

    def true_pose(oid: str, seen: tuple[str, ...] = ()) -> SE3:
        if oid in truth:
            return truth[oid]
        o, T = objs[oid], belief[oid]
        if o.get("fixed", False):
            T = T @ pose_error(rng, o.get("geometry_source", {}), float(pl["fixture_sigma_clip"]))
        elif container.get(oid) in objs and container[oid] not in seen:
            c = container[oid]
            T_c = true_pose(c, (*seen, oid))
            T_rel = belief[c].inverse() @ T  # the seat relation the belief states
            play = pl["contained"]
            seat = _seat(objs[c], T_c, T_c @ T_rel)
            # never further off than the seat's clearance lets the part be (a CPU in its
            # tray's pocket has 0.3 mm a side, less than the profile's play)
            xy = min(float(play["xy_m"]), _clearance_m(o, seat))
            dx, dy = rng.uniform(-xy, xy, 2)
            yaw = seat_yaw(rng, o, seat, float(play["yaw_deg"]), float(dx), float(dy))
            T = T_c @ T_rel
            T = SE3.from_translation([dx, dy, 0.0]) @ SE3(T.rotation, T.translation)
            T = SE3(_rz(yaw).rotation @ T.rotation, T.translation)
        else:
            tb = pl["table"]
            dx, dy = rng.uniform(-tb["xy_m"], tb["xy_m"], 2)
            yaw = rng.uniform(-tb["yaw_deg"], tb["yaw_deg"])
            # turn about the object's own vertical axis, shift on the table
            T = SE3(_rz(yaw).rotation @ T.rotation, T.translation + np.array([dx, dy, 0.0]))
        truth[oid] = T
        return T

    for oid in objs:  # in file order, so the same seed draws the same world
        true_pose(oid)
    perceived = {
        oid: truth[oid] @ pose_error(rng, objs[oid].get("geometry_source", {}), clip)
        for oid in objs
    }
    true_scene = copy.deepcopy(scene)
    for o in true_scene["objects"]:
        o["pose"] = truth[o["id"]].as_dict()
    record = {
        oid: {
            "true_minus_belief": _offset(belief[oid], truth[oid]),
            "perceived_minus_true": _offset(truth[oid], perceived[oid]),
        }
        for oid in objs
    }
    return true_scene, perceived, record
