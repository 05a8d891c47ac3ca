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
    """A box centred on the object's frame."""

    type: Literal["box"] = Field(description="a box")
    size: PositiveVec3 = Field(description="full extents [x, y, z] in m, centred on the frame")


class CylinderGeometry(StrictModel):
    type: Literal["cylinder"] = Field(description="a cylinder along the object frame's z")
    radius: Size = Field(description="radius (half the diameter), m")
    height: Size = Field(description="length along the local z axis, centred")


class MeshGeometry(StrictModel):
    type: Literal["mesh"] = Field(description="a convex mesh read from a file")
    path: Annotated[str, Field(min_length=1, max_length=256)] = Field(
        description="convex mesh file (OBJ/STL) relative to the task file's folder"
    )
    scale: MeshScale = Field(1.0, description="factor from the file's units to metres")


#: most vertices a cloth's mesh may have (each is a 3-DOF body in the simulated world)
MAX_CLOTH_VERTICES = 400


class ClothGeometry(StrictModel):
    """A cloth (a towel, a garment laid out): a sheet ``size`` [x, y] lying in the object
    frame's x-y plane, centred on its origin, ``thickness`` thick. The simulated world
    meshes it into a grid of about ``spacing`` pitch (a MuJoCo flex: the vertices carry the
    mass, the edges do not stretch, the sheet bends and folds freely); its pose is the
    frame that best fits its vertices onto the flat sheet."""

    type: Literal["cloth"] = Field(description="a deformable sheet")
    size: Annotated[list[Size], Field(min_length=2, max_length=2)] = Field(
        description="the sheet's extents [x, y] laid flat, m"
    )
    thickness: Annotated[float, Field(ge=0.001, le=0.02, allow_inf_nan=False)] = Field(
        description="the layer's thickness, m (1-20 mm)"
    )
    spacing: Annotated[float, Field(ge=0.004, le=0.1, allow_inf_nan=False)] = Field(
        0.01, description="the simulated mesh's pitch, m (rounded so the sheet's edges lie on it)"
    )

    def counts(self) -> tuple[int, int]:
        """Vertices along x and y."""
        from costream_plan.cloth import grid_counts

        return grid_counts(self.size, self.spacing)

    @model_validator(mode="after")
    def _mesh(self) -> "ClothGeometry":
        nx, ny = self.counts()
        if nx * ny > MAX_CLOTH_VERTICES:
            raise ValueError(
                f"a {self.size[0]:g} x {self.size[1]:g} m cloth at {self.spacing:g} m pitch has "
                f"{nx * ny} vertices, more than {MAX_CLOTH_VERTICES}; use a larger spacing"
            )
        return self


Geometry = Annotated[
    BoxGeometry | CylinderGeometry | MeshGeometry | ClothGeometry, Field(discriminator="type")
]

#: geometry types that deform (their pose is fitted to their vertices; no rigid tactile model)
DEFORMABLE_GEOMETRIES = ("cloth",)


SurfaceReliefKind = Literal["smooth", "flutes", "knurl", "grain"]


class SurfaceRelief(StrictModel):
    """The relief of an object's surface, as a tactile sensor would feel it.

    The simulated GelSight draws exactly this (an absent ``surface`` is ``smooth``).
    ``flutes``: helical grooves of a drill bit on a cylinder, ``starts`` grooves, each
    advancing ``period_mm`` (the lead) per turn, optionally only above the object-frame
    ``z = runout_z_mm`` (the run-out to the smooth shank). ``knurl``: a diamond knurl,
    two families of grooves at ``±angle_deg``, ``period_mm`` apart. ``grain``: an
    irregular relief (the sum of several groove families at spread angles and periods
    around ``period_mm``, fixed by ``seed``). ``amplitude_mm`` is the groove depth.
    """

    relief: SurfaceReliefKind = Field(
        "smooth", description="the kind of relief: smooth, flutes, knurl or grain"
    )
    amplitude_mm: Annotated[float, Field(gt=0.0, le=5.0, allow_inf_nan=False)] | None = Field(
        None, description="groove depth, mm (at most 5 mm: deeper is a shape, not a relief)"
    )
    period_mm: Annotated[float, Field(gt=0.0, le=2000.0, allow_inf_nan=False)] | None = Field(
        None, description="flutes: lead per turn; knurl: pitch; grain: mean period (mm)"
    )
    angle_deg: Annotated[float, Field(gt=0.0, lt=90.0)] | None = Field(
        None, description="knurl: groove angle to the circumferential axis (default 30)"
    )
    starts: Annotated[int, Field(ge=1, le=8)] | None = Field(
        None, description="flutes: number of grooves (default 2)"
    )
    runout_z_mm: Annotated[float, Field(ge=-2000.0, le=2000.0, allow_inf_nan=False)] | None = Field(
        None, description="flutes: the relief starts above this object-frame z (mm)"
    )
    seed: Annotated[int, Field(ge=0)] | None = Field(None, description="grain: pattern seed")

    @model_validator(mode="after")
    def _params(self) -> "SurfaceRelief":
        if self.relief == "smooth":
            given = [k for k, v in self.model_dump(exclude={"relief"}).items() if v is not None]
            if given:
                raise ValueError(f"a smooth surface takes no parameters; got {', '.join(given)}")
            return self
        missing = [k for k in ("amplitude_mm", "period_mm") if getattr(self, k) is None]
        if missing:
            raise ValueError(f"relief '{self.relief}' needs {' and '.join(missing)}")
        allowed = {
            "flutes": {"starts", "runout_z_mm"},
            "knurl": {"angle_deg"},
            "grain": {"seed"},
        }[self.relief]
        extra = [
            k
            for k in ("angle_deg", "starts", "runout_z_mm", "seed")
            if getattr(self, k) is not None and k not in allowed
        ]
        if extra:
            raise ValueError(
                f"relief '{self.relief}' does not take {', '.join(extra)}; "
                f"it takes amplitude_mm, period_mm{''.join(', ' + a for a in sorted(allowed))}"
            )
        return self


class GeometrySource(StrictModel):
    """Where an object's geometry and pose come from, and how far to trust them."""

    kind: GeometrySourceKind = Field(
        description="calibrated_fixture: measured once and bolted down; template: a known "
        "model placed by perception; estimated: perceived at run time"
    )
    pose_sigma_m: PoseSigmaM = Field(
        0.0, description="standard deviation of the perceived position per axis, m"
    )
    pose_sigma_deg: PoseSigmaDeg = Field(
        0.0, description="standard deviation of the perceived orientation, degrees"
    )


AffordanceType = Literal[
    "bore", "slot", "edge", "socket", "button", "surface", "tip", "shaft", "handle"
]

#: Dimensions each affordance type must state (metres).
AFFORDANCE_REQUIRED_DIMS: dict[str, tuple[str, ...]] = {
    "bore": ("diameter", "depth"),
    "slot": ("width", "length", "depth"),
    "socket": ("width", "length", "depth"),
}


class SocketKey(StrictModel):
    """An orientation key of a socket: a tab standing on the pocket's floor against one of
    its walls, so that only a part with a matching notch (a ``slot`` cut through its edge)
    goes in, and only one way round."""

    side: Literal["+x", "-x", "+y", "-y"] = Field(
        description="the wall the tab stands against (the pocket's ±width/2 along x, "
        "±length/2 along y)"
    )
    offset: Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)] = Field(
        0.0, description="the tab's centre along its wall, from the wall's middle, m"
    )
    width: Size = Field(description="the tab's extent along its wall, m")
    protrusion: Size = Field(description="how far the tab stands out of its wall, m")


class SlotLatch(StrictModel):
    """A latching slot (a DIMM socket's): its floor is a spring-loaded seat that gives way
    only past ``force_n``; pushed down by ``travel`` to the slot's ``depth``, it closes two
    latches at the slot's ends, whose tabs swing in over the slot ``tab_height`` above its
    mouth and reach ``tab_reach`` in past its ends (into notches of the part), and a detent
    keeps it there. A board not pushed past the force stays unlatched; one whose notches
    are not where the tabs go keeps them from closing."""

    force_n: Annotated[float, Field(gt=0.0, le=40.0, allow_inf_nan=False)] = Field(
        description="the seating force: the seat gives way above it, N"
    )
    travel: Size = Field(description="the seat's stroke, m; it ends at the slot's depth")
    tab_height: Size = Field(description="the closed tabs' centre above the slot's mouth, m")
    tab_reach: Size = Field(description="how far the closed tabs reach in past the slot's ends, m")


class SurfaceMarking(StrictModel):
    """Marker ink on a surface (a whiteboard's), for a wiping task and its judge: a
    rectangle ``size`` [x, y] (m) centred on the surface frame, erased wherever the held
    tool's face passes over it pressing with a normal force inside ``force_band_n``; the
    wipe succeeds when at least ``min_erased`` of it is erased."""

    size: Annotated[list[Size], Field(min_length=2, max_length=2)] = Field(
        description="the marked rectangle [x, y], m, centred on the surface frame"
    )
    force_band_n: Annotated[
        list[Annotated[float, Field(ge=0.0, le=50.0, allow_inf_nan=False)]],
        Field(min_length=2, max_length=2),
    ] = Field(description="[lowest, highest] normal force that erases, N")
    min_erased: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = Field(
        description="the fraction of the marked rectangle a wipe must erase"
    )

    @model_validator(mode="after")
    def _band(self) -> "SurfaceMarking":
        lo, hi = self.force_band_n
        if not lo < hi:
            raise ValueError(f"force_band_n [{lo:g}, {hi:g}]: the lowest must be below the highest")
        return self


class Affordance(StrictModel):
    """An interaction part of an object, with its task frame relative to the object.

    Cavities are cut in the simulated world: a ``bore`` (``diameter``, ``depth``, optional
    ``chamfer``) along the frame's z; a ``slot`` with ``width`` along the
    frame's x, ``length`` along its y, ``depth`` along z (into the part) and an optional
    45° ``chamfer`` round its mouth; a ``socket`` (a pocket, an open box's inside) with the
    dimensions of a slot and optional orientation ``keys``.

    A ``button`` with ``travel`` and ``stiffness`` is a spring-loaded push button: a round
    cap of ``diameter`` whose top face is the frame's origin at rest, on a prismatic joint
    along the frame's z. Pressed, it moves in against a spring of ``stiffness`` N/m until
    it stops at ``travel`` metres; let go, the spring returns it. A ``button`` without them
    is a rigid part of its object.

    A cavity's ``min_inside_fraction`` is what a deformable part (a cloth) put into it must
    leave inside: the share of its vertices within the cavity's walls, below its mouth.
    """

    id: Identifier = Field(description="name, unique among the object's grasps and affordances")
    type: AffordanceType = Field(
        description="what it is: a cavity (bore, slot, socket), a button, a surface, or a "
        "feature of a part (edge, tip, shaft, handle)"
    )
    pose: Pose = Field(
        IDENTITY_POSE,
        description="its task frame in the object's frame: z the progress axis (into a "
        "cavity from its mouth, into a surface, along a button's press; out of a tip)",
    )
    diameter: Size | None = Field(None, description="bore, button: diameter, m")
    depth: Size | None = Field(
        None, description="bore, slot, socket: depth along the frame's z from the mouth, m"
    )
    chamfer: NonNegSize | None = Field(
        None, description="bore, slot: width of a 45° lead-in round the mouth, m"
    )
    width: Size | None = Field(None, description="slot, socket: extent along the frame's x, m")
    length: Size | None = Field(None, description="slot, socket: extent along the frame's y, m")
    travel: Size | None = Field(
        None, description="button: how far the cap moves in before its stop, m"
    )
    stiffness: Stiffness | None = Field(
        None, description="button: spring stiffness along the frame's z, N/m"
    )
    marking: SurfaceMarking | None = Field(
        None, description="surface: marker ink a wipe erases (its judge reads the true world)"
    )
    latch: SlotLatch | None = Field(
        None, description="slot: a spring seat and two latches that close when it is pushed in"
    )
    keys: Annotated[list[SocketKey], Field(max_length=4)] | None = Field(
        None, description="socket: orientation keys standing in the pocket"
    )
    tilt_tolerance_deg: Annotated[float, Field(gt=0.0, le=30.0, allow_inf_nan=False)] | None = (
        Field(
            None,
            description=(
                "a part set in this cavity must sit flat within this tilt (degrees) to count "
                "as seated; absent: the evaluation profile's tolerance"
            ),
        )
    )
    min_inside_fraction: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] | None = (
        Field(
            None,
            description=(
                "cavity: the share of a deformable part's vertices (a cloth's) that must end "
                "inside it, within its walls and below its mouth; absent: 0.9"
            ),
        )
    )
    switch_at: Size | None = Field(
        None,
        description=(
            "button: a push-on / push-off switch (a lamp's): each push of the cap past this "
            "travel (m, less than travel) and back out toggles it; off at the start"
        ),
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
        if self.marking is not None and self.type != "surface":
            raise ValueError(
                f"marking describes ink on a surface; an affordance of type '{self.type}' "
                "cannot have it"
            )
        if self.latch is not None:
            if self.type != "slot":
                raise ValueError(
                    f"latch describes a latching slot; an affordance of type '{self.type}' "
                    "cannot have one"
                )
            assert self.depth is not None and self.length is not None
            if self.latch.travel >= self.depth:
                raise ValueError(
                    f"latch.travel ({self.latch.travel:g} m) must be less than the slot's "
                    f"depth ({self.depth:g} m): the seat's stroke ends at the depth"
                )
            if self.latch.tab_reach >= self.length / 2:
                raise ValueError(
                    f"latch.tab_reach ({self.latch.tab_reach:g} m) reaches past the slot's "
                    f"middle ({self.length / 2:g} m from each end)"
                )
        if self.keys:
            if self.type != "socket":
                raise ValueError(
                    f"keys describe a socket's orientation keys; an affordance of type "
                    f"'{self.type}' cannot have them"
                )
            for n, k in enumerate(self.keys):
                along = self.length if k.side[1] == "x" else self.width
                across = self.width if k.side[1] == "x" else self.length
                assert along is not None and across is not None  # required dims, checked above
                if abs(k.offset) + k.width / 2 > along / 2 + 1e-12:
                    raise ValueError(
                        f"keys[{n}]: the tab ({k.width:g} m wide at {k.offset:+g} m) runs past "
                        f"the end of its wall ({along:g} m long)"
                    )
                if k.protrusion >= across:
                    raise ValueError(
                        f"keys[{n}]: the tab stands {k.protrusion:g} m out of its wall, as far "
                        f"as the pocket is wide there ({across:g} m)"
                    )
        if self.min_inside_fraction is not None and self.type not in ("bore", "slot", "socket"):
            raise ValueError(
                f"min_inside_fraction describes what a cavity holds; an affordance of type "
                f"'{self.type}' is not a cavity (bore, slot, socket)"
            )
        if self.switch_at is not None:
            if self.travel is None:
                raise ValueError(
                    "switch_at describes the switch of a spring-loaded button (type button "
                    "with travel, stiffness and diameter)"
                )
            if self.switch_at >= self.travel:
                raise ValueError(
                    f"switch_at ({self.switch_at:g} m) must be less than the button's travel "
                    f"({self.travel:g} m): the cap could never reach it"
                )
        return self


class Grasp(StrictModel):
    """A grasp: the TCP pose in the object frame when the object is held this way, and
    optionally how hard the hand may squeeze it there (a cup, a thin board)."""

    id: Identifier = Field(description="name, unique among the object's grasps and affordances")
    pose: Pose = Field(
        description="the TCP's pose in the object's frame when held this way (TCP z out of "
        "the hand; the fingers close along the TCP's y)"
    )
    force_n: Annotated[float, Field(gt=0.0, le=70.0, allow_inf_nan=False)] | None = Field(
        None,
        description=(
            "grip force for this grasp, N (at most the gripper's continuous force); "
            "absent: the platform's grasp force"
        ),
    )


#: affordances that are cut into or built onto a rigid body
_RIGID_AFFORDANCES = ("bore", "slot", "socket", "button", "shaft", "handle")


class SceneObject(StrictModel):
    """An object on the table (or held): its pose, shape, mass, how well it is known, and
    its grasps and affordances."""

    id: Identifier = Field(
        description="name; tasks refer to it and to its parts as <object>.<part>"
    )
    class_: Identifier = Field(alias="class", description="what kind of thing it is (a label)")
    fixed: bool = Field(False, description="bolted down: the simulated world does not move it")
    pose: Pose = Field(description="its frame in the world frame (table top z = 0)")
    geometry: Geometry = Field(description="its shape, by type: box, cylinder, mesh or cloth")
    mass: Mass = Field(description="mass, kg")
    geometry_source: GeometrySource = Field(
        description="where its pose comes from and how far to trust it"
    )
    surface: SurfaceRelief | None = Field(
        None, description="surface relief felt by a tactile sensor; absent = smooth"
    )
    grasps: Annotated[list[Grasp], Field(max_length=MAX_PARTS_PER_OBJECT)] = Field(
        default_factory=list, description="the ways the hand may hold it"
    )
    affordances: Annotated[list[Affordance], Field(max_length=MAX_PARTS_PER_OBJECT)] = Field(
        default_factory=list, description="the parts of it a task acts on, each with a frame"
    )

    model_config = StrictModel.model_config | {"populate_by_name": True}

    @model_validator(mode="after")
    def _unique_parts(self) -> "SceneObject":
        seen: set[str] = set()
        for part in [*self.grasps, *self.affordances]:
            if part.id in seen:
                raise ValueError(f"object '{self.id}' has two grasps/affordances named '{part.id}'")
            seen.add(part.id)
        if (
            self.surface is not None
            and self.surface.relief == "flutes"
            and self.geometry.type != "cylinder"
        ):
            raise ValueError(
                f"object '{self.id}': relief 'flutes' needs a cylinder geometry, "
                f"got '{self.geometry.type}' (use knurl, grain or smooth)"
            )
        if self.geometry.type in DEFORMABLE_GEOMETRIES:
            what = f"object '{self.id}' is a {self.geometry.type}"
            if self.fixed:
                raise ValueError(f"{what}: a deformable object cannot be fixed")
            if self.surface is not None and self.surface.relief != "smooth":
                raise ValueError(
                    f"{what}: the simulated tactile sensor draws reliefs on rigid parts only"
                )
            rigid = [a.id for a in self.affordances if a.type in _RIGID_AFFORDANCES]
            if rigid:
                raise ValueError(
                    f"{what}: it cannot carry cavities or buttons ({', '.join(rigid)}); "
                    "a deformable object has grasps and surface, edge or tip affordances"
                )
        return self


class SceneFrame(StrictModel):
    """A named frame, relative to ``parent`` (``world``, another frame, or an object part)."""

    id: Identifier = Field(description="name of the frame")
    parent: FrameRef = Field(
        "world", description="the frame it is relative to: world, a frame, an object or a part"
    )
    pose: Pose = Field(description="its pose in the parent frame")


PredicateRelation = Literal["on", "in", "inside", "above", "held", "clear", "aligned", "near"]


class Predicate(StrictModel):
    """A symbolic fact about the scene, ``relation(args...)``: ``in: [part, holder]`` seats
    a part in a better-known holder (the compiler locates it by the seat; the randomised
    trials draw it within the seat's play)."""

    relation: PredicateRelation = Field(description="the relation")
    args: Annotated[list[Identifier], Field(min_length=1, max_length=3)] = Field(
        description="the object ids it relates, in order (in: [part, container])"
    )


class RobotState(StrictModel):
    """The robot at the start of the task."""

    q: Annotated[list[JointRad], Field(min_length=7, max_length=7)] = Field(
        description="the arm's seven joint positions, rad"
    )
    gripper_width: Annotated[float, Field(ge=0.0, le=0.08, allow_inf_nan=False)] = Field(
        0.08, description="the hand's opening, m"
    )
    held_object: Identifier | None = Field(
        None, description="the object in the hand at the start (its first grasp), if any"
    )


class Scene(StrictModel):
    """The Scene Summary X̂."""

    frames: Annotated[list[SceneFrame], Field(max_length=MAX_FRAMES)] = Field(
        default_factory=list, description="named frames beyond the objects' own"
    )
    objects: Annotated[list[SceneObject], Field(min_length=1, max_length=MAX_OBJECTS)] = Field(
        description="the objects in the cell"
    )
    predicates: Annotated[list[Predicate], Field(max_length=MAX_PREDICATES)] = Field(
        default_factory=list, description="symbolic facts (in, on, clear, ...)"
    )
    robot: RobotState = Field(description="the robot's state at the start")
