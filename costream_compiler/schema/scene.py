"""The Scene Summary: objects, frames, predicates and robot state (paper Sec. 3.1).

Poses of objects are in the world frame; grasp and affordance frames are relative to
their object. A grasp frame is the pose of the robot's TCP in the object frame when the
object is held that way (TCP z points out of the hand). An affordance frame is its
interaction/task frame: z is the progress axis (into a bore or slot, into a surface).
"""

from typing import Annotated, Literal

from pydantic import Field, model_validator

from costream_compiler.schema.bounds import (
    MAX_FRAMES,
    MAX_OBJECTS,
    MAX_PARTS_PER_OBJECT,
    MAX_PREDICATES,
    JointRad,
    Mass,
    MeshScale,
    NonNegSize,
    PoseSigmaDeg,
    PoseSigmaM,
    Size,
    Stiffness,
)
from costream_compiler.schema.common import (
    IDENTITY_POSE,
    FrameRef,
    GeometrySourceKind,
    Identifier,
    Pose,
    PositiveVec3,
    StrictModel,
)


class BoxGeometry(StrictModel):
    type: Literal["box"]
    size: PositiveVec3 = Field(description="full extents [x, y, z] in m, centred on the frame")


class CylinderGeometry(StrictModel):
    type: Literal["cylinder"]
    radius: Size
    height: Size = Field(description="length along the local z axis, centred")


class MeshGeometry(StrictModel):
    type: Literal["mesh"]
    path: Annotated[str, Field(min_length=1, max_length=256)] = Field(
        description="convex mesh file (OBJ/STL) relative to the task file's folder"
    )
    scale: MeshScale = 1.0


Geometry = Annotated[BoxGeometry | CylinderGeometry | MeshGeometry, Field(discriminator="type")]


class GeometrySource(StrictModel):
    """Where an object's geometry and pose come from, and how far to trust them."""

    kind: GeometrySourceKind
    pose_sigma_m: PoseSigmaM = 0.0
    pose_sigma_deg: PoseSigmaDeg = 0.0


AffordanceType = Literal[
    "bore", "slot", "edge", "socket", "button", "surface", "tip", "shaft", "handle"
]

#: Dimensions each affordance type must state (metres).
AFFORDANCE_REQUIRED_DIMS: dict[str, tuple[str, ...]] = {
    "bore": ("diameter", "depth"),
    "slot": ("width", "length", "depth"),
    "socket": ("width", "length", "depth"),
}


class Affordance(StrictModel):
    """An interaction part of an object, with its task frame relative to the object.

    Cavities are cut in the simulated world: a ``bore`` (``diameter``, ``depth``, optional
    ``chamfer``) along the frame's z; a ``slot`` with ``width`` along the
    frame's x, ``length`` along its y and ``depth`` along z (into the part). A ``socket``
    has the dimensions of a slot but the simulated world cannot cut it, so a task with one
    is refused when it compiles (costream_compiler/feasibility.py).

    A ``button`` with ``travel`` and ``stiffness`` is a spring-loaded push button: a round
    cap of ``diameter`` whose top face is the frame's origin at rest, on a prismatic joint
    along the frame's z. Pressed, it moves in against a spring of ``stiffness`` N/m until
    it stops at ``travel`` metres; let go, the spring returns it. A ``button`` without them
    is a rigid part of its object.
    """

    id: Identifier
    type: AffordanceType
    pose: Pose = IDENTITY_POSE
    diameter: Size | None = None
    depth: Size | None = None
    chamfer: NonNegSize | None = None
    width: Size | None = None
    length: Size | None = None
    travel: Size | None = Field(
        None, description="button: how far the cap moves in before its stop, m"
    )
    stiffness: Stiffness | None = Field(
        None, description="button: spring stiffness along the frame's z, N/m"
    )

    @model_validator(mode="after")
    def _dims(self) -> "Affordance":
        missing = [
            d for d in AFFORDANCE_REQUIRED_DIMS.get(self.type, ()) if getattr(self, d) is None
        ]
        if missing:
            raise ValueError(
                f"affordance of type '{self.type}' needs {', '.join(missing)} (metres)"
            )
        spring = {"travel": self.travel, "stiffness": self.stiffness}
        if any(v is not None for v in spring.values()):
            if self.type != "button":
                raise ValueError(
                    f"travel and stiffness describe a spring-loaded button; an affordance of "
                    f"type '{self.type}' cannot have them"
                )
            need = [k for k, v in {**spring, "diameter": self.diameter}.items() if v is None]
            if need:
                raise ValueError(
                    "a spring-loaded button needs travel (m), stiffness (N/m) and diameter (m); "
                    f"missing {', '.join(need)}"
                )
        return self


class Grasp(StrictModel):
    """A grasp: the TCP pose in the object frame when the object is held this way."""

    id: Identifier
    pose: Pose


class SceneObject(StrictModel):
    id: Identifier
    class_: Identifier = Field(alias="class")
    fixed: bool = False
    pose: Pose
    geometry: Geometry
    mass: Mass
    geometry_source: GeometrySource
    grasps: Annotated[list[Grasp], Field(max_length=MAX_PARTS_PER_OBJECT)] = Field(
        default_factory=list
    )
    affordances: Annotated[list[Affordance], Field(max_length=MAX_PARTS_PER_OBJECT)] = Field(
        default_factory=list
    )

    model_config = StrictModel.model_config | {"populate_by_name": True}

    @model_validator(mode="after")
    def _unique_parts(self) -> "SceneObject":
        seen: set[str] = set()
        for part in [*self.grasps, *self.affordances]:
            if part.id in seen:
                raise ValueError(f"object '{self.id}' has two grasps/affordances named '{part.id}'")
            seen.add(part.id)
        return self


class SceneFrame(StrictModel):
    """A named frame, relative to ``parent`` (``world``, another frame, or an object part)."""

    id: Identifier
    parent: FrameRef = "world"
    pose: Pose


PredicateRelation = Literal["on", "in", "inside", "above", "held", "clear", "aligned", "near"]


class Predicate(StrictModel):
    relation: PredicateRelation
    args: Annotated[list[Identifier], Field(min_length=1, max_length=3)]


class RobotState(StrictModel):
    q: Annotated[list[JointRad], Field(min_length=7, max_length=7)]
    gripper_width: Annotated[float, Field(ge=0.0, le=0.08, allow_inf_nan=False)] = 0.08
    held_object: Identifier | None = None


class Scene(StrictModel):
    """The Scene Summary X̂."""

    frames: Annotated[list[SceneFrame], Field(max_length=MAX_FRAMES)] = Field(default_factory=list)
    objects: Annotated[list[SceneObject], Field(min_length=1, max_length=MAX_OBJECTS)]
    predicates: Annotated[list[Predicate], Field(max_length=MAX_PREDICATES)] = Field(
        default_factory=list
    )
    robot: RobotState
