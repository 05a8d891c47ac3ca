"""Physically sensible ranges for every number a task or scene file may carry.

A task describes a table-top scene for one arm: nothing in it is kilometres away, weighs a
tonne or is a nanometre thin. Numbers outside these ranges are typing mistakes (or hostile
files) that would otherwise compile into motions lasting years or crash the trajectory
sampler, so the schema refuses them with the range and unit in the message. Every range is
stated once, here; the models in this package use the annotated types below.

All ranges are inclusive; NaN and infinities are refused everywhere.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, Field

#: |coordinate| of any position (object, frame, grasp, affordance, keypoint), m. The Panda
#: reaches 0.855 m; a few metres leaves room for a frame parked beside the workspace.
MAX_POSITION_M = 3.0
#: Smallest and largest extent of a part or cavity (box size, radius, bore depth, ...), m.
MIN_SIZE_M = 1e-4
MAX_SIZE_M = 2.0
#: Largest geometric motion parameter of a stage (lift height, standoff, depth, ...), m.
MAX_MOTION_M = 1.0
#: Longest path one stage's nominal motion may follow, m (a coverage pass over a 0.5 m
#: square at 2.5 cm lanes is ~10 m); beyond it the motion is a typing mistake, and sampling
#: it would take the compiler minutes.
MAX_STAGE_PATH_M = 20.0
#: Mass of one object, kg (the Panda's payload is 3 kg; heavier fixtures are fixed).
MIN_MASS_KG = 1e-4
MAX_MASS_KG = 20.0
#: |roll|, |pitch|, |yaw| of an ``rpy_deg`` rotation, degrees.
MAX_ANGLE_DEG = 360.0
#: |joint position| of the robot's start configuration, rad (tighter: the calibration's
#: joint limits, checked when the task compiles).
MAX_JOINT_RAD = 2 * math.pi
#: Stated pose uncertainty of a geometry source.
MAX_POSE_SIGMA_M = 0.1
MAX_POSE_SIGMA_DEG = 45.0
#: Spring stiffness of a push button, N/m.
MAX_STIFFNESS_NPM = 1e6
#: Scale factor applied to a mesh file's coordinates.
MIN_MESH_SCALE = 1e-3
MAX_MESH_SCALE = 1e3


def _fmt(x: float) -> str:
    return f"{x:g}"


def bounded(lo: float, hi: float, unit: str, what: str, *, lo_open: bool = False) -> Any:
    """A float type refusing values outside ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``).

    The message names the value, the range with its unit and what the number is; the
    JSON Schema carries ``minimum`` / ``exclusiveMinimum`` and ``maximum``.
    """
    u = f" {unit}" if unit else ""
    lo_txt = f"more than {_fmt(lo)}{u}" if lo_open else f"{_fmt(lo)}{u}"

    def check(v: float) -> float:
        if (v <= lo if lo_open else v < lo) or v > hi:
            rng = f"{lo_txt} to {_fmt(hi)}{u}" if not lo_open else f"{lo_txt}, at most {hi:g}{u}"
            raise ValueError(f"{v:g}{u} is out of range for {what}; expected {rng}")
        return v

    limits = {"exclusiveMinimum" if lo_open else "minimum": lo, "maximum": hi}
    return Annotated[
        float, Field(allow_inf_nan=False, json_schema_extra=limits), AfterValidator(check)
    ]


Coordinate = bounded(-MAX_POSITION_M, MAX_POSITION_M, "m", "a position coordinate")
Size = bounded(MIN_SIZE_M, MAX_SIZE_M, "m", "a part or cavity dimension")
NonNegSize = bounded(0.0, MAX_SIZE_M, "m", "a part or cavity dimension")
MotionLength = bounded(0.0, MAX_MOTION_M, "m", "a stage's motion parameter")
PositiveMotionLength = bounded(0.0, MAX_MOTION_M, "m", "a stage's motion parameter", lo_open=True)
SignedMotionLength = bounded(-MAX_MOTION_M, MAX_MOTION_M, "m", "a stage's motion parameter")
Mass = bounded(MIN_MASS_KG, MAX_MASS_KG, "kg", "an object's mass")
AngleDeg = bounded(-MAX_ANGLE_DEG, MAX_ANGLE_DEG, "deg", "an angle")
JointRad = bounded(-MAX_JOINT_RAD, MAX_JOINT_RAD, "rad", "a joint position")
PoseSigmaM = bounded(0.0, MAX_POSE_SIGMA_M, "m", "a position uncertainty")
PoseSigmaDeg = bounded(0.0, MAX_POSE_SIGMA_DEG, "deg", "an orientation uncertainty")
Stiffness = bounded(0.0, MAX_STIFFNESS_NPM, "N/m", "a spring stiffness", lo_open=True)
MeshScale = bounded(MIN_MESH_SCALE, MAX_MESH_SCALE, "", "a mesh scale factor")

#: Longest lists a task may hold (a 1 MB file could otherwise ask for 10^5 stages, each
#: solved and sampled at compile time).
MAX_OBJECTS = 100
MAX_FRAMES = 100
MAX_STAGES = 100
MAX_PARTS_PER_OBJECT = 50
MAX_RESIDUALS = 32
MAX_PREDICATES = 300
MAX_RECOVERY_RULES = 16
