"""Shared schema pieces: the strict base model, finite numbers, poses, axes, frame refs.

Every model forbids unknown fields and is strict (no "1" -> 1 coercion). Floats must be
finite (NaN and infinity are rejected wherever a number is expected).
"""

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from costream_compiler.schema.bounds import AngleDeg, Coordinate, Size
from costream_plan.se3 import SE3


class StrictModel(BaseModel):
    """Base of every spec model: strict types, unknown fields rejected, immutable."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


Finite = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
#: A point or position in metres, each coordinate within bounds.MAX_POSITION_M.
Vec3 = Annotated[list[Coordinate], Field(min_length=3, max_length=3)]
Vec4 = Annotated[list[Finite], Field(min_length=4, max_length=4)]
#: Roll, pitch, yaw in degrees.
AnglesDeg3 = Annotated[list[AngleDeg], Field(min_length=3, max_length=3)]
#: Full extents of a part, each within bounds.MIN_SIZE_M..MAX_SIZE_M.
PositiveVec3 = Annotated[list[Size], Field(min_length=3, max_length=3)]
Identifier = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$", max_length=64)]

#: A reference to a frame: ``world``, a scene frame id, an object id, or
#: ``<object>.<grasp or affordance id>``; ``tcp`` is the robot's tool centre point.
FrameRef = Annotated[
    str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*(\.[A-Za-z_][A-Za-z0-9_\-]*)?$", max_length=129)
]

AxisName = Literal["x", "y", "z", "rx", "ry", "rz"]
AxisGroup = Literal[
    "progress", "lateral", "roll", "pitch", "yaw", "normal", "translation", "rotation", "all"
]
AxisRef = AxisName | AxisGroup

AXES: tuple[AxisName, ...] = ("x", "y", "z", "rx", "ry", "rz")
AXIS_GROUPS: dict[str, tuple[AxisName, ...]] = {
    "progress": ("z",),
    "normal": ("z",),
    "lateral": ("x", "y"),
    "roll": ("rx",),
    "pitch": ("ry",),
    "yaw": ("rz",),
    "translation": ("x", "y", "z"),
    "rotation": ("rx", "ry", "rz"),
    "all": AXES,
}


def expand_axes(refs: list[str] | tuple[str, ...]) -> tuple[AxisName, ...]:
    """Expand axis names and groups to a sorted tuple of axis names (order x..rz)."""
    out: set[str] = set()
    for r in refs:
        out.update(AXIS_GROUPS.get(r, (r,)))
    return tuple(a for a in AXES if a in out)


def axis_mask(refs: list[str] | tuple[str, ...]) -> list[bool]:
    s = set(expand_axes(refs))
    return [a in s for a in AXES]


ControllerProfileId = Literal[
    "free_space",
    "guarded_approach",
    "compliant_insertion",
    "high_force_press",
    "force_press",
    "surface_wiping",
    "search_press",
]
GuardProfileId = Literal[
    "delicate_placement", "rigid_insertion", "high_force_locking", "surface_wiping"
]
SpeedLevel = Literal["slow", "medium", "fast"]
GeometrySourceKind = Literal["calibrated_fixture", "template", "estimated"]

QUAT_UNIT_TOL = 1e-3


def _check_quat(q: list[float]) -> list[float]:
    n = math.sqrt(sum(v * v for v in q))
    if n < 1e-12:
        raise ValueError("quaternion is zero; expected a unit quaternion [w, x, y, z]")
    if abs(n - 1.0) > QUAT_UNIT_TOL:
        raise ValueError(
            f"quaternion is not unit (norm {n:.6g}); expected a unit quaternion "
            f"[w, x, y, z] with norm 1 ± {QUAT_UNIT_TOL}"
        )
    return q


class Pose(StrictModel):
    """A pose: ``pos`` in metres and exactly one of ``quat_wxyz`` or ``rpy_deg``.

    ``rpy_deg`` is fixed-axis roll-pitch-yaw in degrees, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
    """

    pos: Vec3 = Field(description="position [x, y, z], m")
    quat_wxyz: Annotated[Vec4, AfterValidator(_check_quat)] | None = Field(
        None, description="orientation as a unit quaternion [w, x, y, z] (w first)"
    )
    rpy_deg: AnglesDeg3 | None = Field(
        None, description="orientation as fixed-axis roll, pitch, yaw, degrees"
    )

    @model_validator(mode="after")
    def _one_rotation(self) -> "Pose":
        if (self.quat_wxyz is None) == (self.rpy_deg is None):
            both = "both" if self.quat_wxyz is not None else "neither"
            raise ValueError(
                f"{both} of 'quat_wxyz' and 'rpy_deg' given; expected exactly one of them"
            )
        return self

    def to_se3(self) -> SE3:
        if self.quat_wxyz is not None:
            return SE3.from_pos_quat(self.pos, self.quat_wxyz)
        assert self.rpy_deg is not None
        return SE3.from_rpy_deg(self.pos, self.rpy_deg)


IDENTITY_POSE = Pose(pos=[0.0, 0.0, 0.0], quat_wxyz=[1.0, 0.0, 0.0, 0.0])
