"""A grounding problem in a form that survives into the plan and can be solved again.

The compiler writes each stage's objective as a list of term records whose targets are
given *relative to an object* (``{"object": "fixture", "T_obj_target": {...}}``; ``object``
is ``null`` for world-fixed frames, whose ``T_obj_target`` is then their world pose). The
same records are turned into solver terms by :func:`build_terms` at compile time (with the
Scene Summary's object poses) and at run time on re-observation (with the newly observed
poses), so the runtime re-grounds exactly the objective the compiler grounded.
"""

from collections.abc import Callable
from typing import Any

import numpy as np

from costream_plan.grounding.residuals import (
    AxisAlign,
    FrameAlign,
    OrientationAlign,
    PointAlign,
    PointOnPlane,
    Residual,
    Standoff,
)
from costream_plan.se3 import SE3

ObjectPoseFn = Callable[[str], SE3]
_AXIS = {"x": 0, "y": 1, "z": 2}


def target_world_pose(target: dict[str, Any], object_pose: ObjectPoseFn) -> SE3:
    T_obj_t = SE3.from_dict(target["T_obj_target"])
    return T_obj_t if target["object"] is None else object_pose(target["object"]) @ T_obj_t


def build_terms(problem: list[dict[str, Any]], object_pose: ObjectPoseFn) -> list[Residual]:
    """Solver terms of a stored problem, with targets placed by ``object_pose(id)``."""
    terms: list[Residual] = []
    for t in problem:
        T = target_world_pose(t["target"], object_pose)
        kind, w = t["type"], float(t["weight"])
        if kind == "frame_align":
            terms.append(FrameAlign(T, weight=w))
        elif kind == "point_align":
            terms.append(PointAlign(t["point_I"], T @ np.array(t["point_target"]), weight=w))
        elif kind == "axis_align":
            terms.append(
                AxisAlign(
                    np.eye(3)[:, _AXIS[t["axis_I"]]],
                    T.rotation[:, _AXIS[t["target_axis"]]],
                    weight=w,
                    sign_aware=t["sign_aware"],
                )
            )
        elif kind == "orientation_align":
            terms.append(
                OrientationAlign(
                    T.rotation,
                    weight=w,
                    free_axis=t["free_axis"],
                    turn_symmetry_deg=t.get("turn_symmetry_deg"),
                )
            )
        elif kind == "standoff":
            sign = -1.0 if t["axis"].startswith("-") else 1.0
            terms.append(
                Standoff(
                    t["point_I"],
                    T @ np.array(t["point_target"]),
                    sign * T.rotation[:, _AXIS[t["axis"][-1]]],
                    t["distance_m"],
                    weight=w,
                )
            )
        elif kind == "point_on_plane":
            terms.append(PointOnPlane(t["point_I"], T.translation, T.rotation[:, 2], weight=w))
        else:
            raise ValueError(f"unknown grounding term type {kind!r}")
    return terms


def has_full_orientation(problem: list[dict[str, Any]]) -> bool:
    """True when some term fixes the whole orientation (a cold solve is then exact)."""
    return any(
        t["type"] == "frame_align"
        or (t["type"] == "orientation_align" and t.get("free_axis") is None)
        for t in problem
    )
