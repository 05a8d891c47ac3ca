"""Stage Specification S^k = (Φ, F, E, G, R) and Composition Specification C^k = (F, O, B, H).

The paper's Sec. "Stage Compilation": a stage configures built-in behavior templates and
controller profiles, never free-form code, gains or thresholds. The only numbers a stage
may carry are geometry (metres, ``_m``) and residual weights; every gain, threshold, speed
and timeout comes from the platform calibration through profile IDs and symbolic levels.

Stages are a discriminated union on ``kind``; each kind requires the fields it needs
(``STAGE_KINDS`` below is the one table saying which).
"""

import functools
import operator
from typing import Annotated, Any, Literal

from pydantic import Field, create_model, model_validator

from costream_compiler.motion.templates import SearchPattern
from costream_compiler.motion.templates import TemplateName as MotionTemplateName
from costream_compiler.schema.bounds import (
    MAX_RECOVERY_RULES,
    MAX_RESIDUALS,
    MAX_STAGE_PATH_M,
    MotionLength,
    PositiveMotionLength,
    SignedMotionLength,
)
from costream_compiler.schema.common import (
    AxisName,
    AxisRef,
    ControllerProfileId,
    FrameRef,
    GuardProfileId,
    Identifier,
    PositiveFloat,
    SpeedLevel,
    StrictModel,
    Vec3,
)

# ---------------------------------------------------------------------------------------
# Φ: relational objective (residual terms for the grounding solver)
# ---------------------------------------------------------------------------------------

Weight = Annotated[float, Field(ge=0.0, le=1e6, allow_inf_nan=False)]


class FrameAlignTerm(StrictModel):
    """The anchor equals the target frame (position and orientation)."""

    type: Literal["frame_align"] = Field(description="the term's kind")
    target: FrameRef = Field(description="the frame the term relates the task frame to")
    weight: Weight = Field(1.0, description="the term's weight in the grounding cost")


class PointAlignTerm(StrictModel):
    """A keypoint fixed in the task frame lands on a keypoint fixed on the target (m²)."""

    type: Literal["point_align"] = Field(description="the term's kind")
    point_I: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        description="a point fixed in the task frame, m",
    )
    target: FrameRef = Field(description="the frame the term relates the task frame to")
    point_target: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        description="a point fixed in the target frame, m",
    )
    weight: Weight = Field(1.0, description="the term's weight in the grounding cost")


class AxisAlignTerm(StrictModel):
    """An axis of the task frame aligns with an axis of the target (dimensionless)."""

    type: Literal["axis_align"] = Field(description="the term's kind")
    axis_I: Literal["x", "y", "z"] = Field("z", description="the task frame's axis")
    target: FrameRef = Field(description="the frame the term relates the task frame to")
    target_axis: Literal["x", "y", "z"] = Field("z", description="the target's axis")
    sign_aware: bool = Field(
        True, description="the axes must point the same way (false: parallel either way)"
    )
    weight: Weight = Field(1.0, description="the term's weight in the grounding cost")


class OrientationAlignTerm(StrictModel):
    """The task frame's orientation equals the target's; ``free_axis`` leaves one rotation free."""

    type: Literal["orientation_align"] = Field(description="the term's kind")
    target: FrameRef = Field(description="the frame the term relates the task frame to")
    free_axis: Literal["x", "y", "z"] | None = Field(
        None, description="a rotation about this axis is left free (a round bit's turn)"
    )
    weight: Weight = Field(1.0, description="the term's weight in the grounding cost")


class StandoffTerm(StrictModel):
    """A task-frame keypoint held ``distance_m`` from a target point along a target axis."""

    type: Literal["standoff"] = Field(description="the term's kind")
    point_I: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        description="a point fixed in the task frame, m",
    )
    target: FrameRef = Field(description="the frame the term relates the task frame to")
    point_target: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        description="a point fixed in the target frame, m",
    )
    axis: Literal["x", "y", "z", "-x", "-y", "-z"] = Field(
        "-z", description="the target's axis along which the distance is held"
    )
    distance_m: SignedMotionLength = Field(description="the distance along that axis, m")
    weight: Weight = Field(1.0, description="the term's weight in the grounding cost")


class PointOnPlaneTerm(StrictModel):
    """A task-frame keypoint lies on the target's x-y plane (its z is the plane normal)."""

    type: Literal["point_on_plane"] = Field(description="the term's kind")
    point_I: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        description="a point fixed in the task frame, m",
    )
    target: FrameRef = Field(description="the frame the term relates the task frame to")
    weight: Weight = Field(1.0, description="the term's weight in the grounding cost")


ObjectiveTerm = Annotated[
    FrameAlignTerm
    | PointAlignTerm
    | AxisAlignTerm
    | OrientationAlignTerm
    | StandoffTerm
    | PointOnPlaneTerm,
    Field(discriminator="type"),
]

Relation = Literal[
    "reach",
    "grasp",
    "lift",
    "carry",
    "align",
    "insert_into",
    "press_on",
    "place_on",
    "place_in",
    "wipe_over",
    "release",
    "retreat_from",
    "go_home",
]


class Objective(StrictModel):
    """Φ^k: the relation to achieve and (optionally) the residual terms that ground it.

    Without ``residuals`` the anchor is the stage's task frame itself (exact, no solve).
    """

    relation: Relation = Field(description="what the stage achieves (reach, insert_into, ...)")
    residuals: Annotated[list[ObjectiveTerm], Field(max_length=MAX_RESIDUALS)] = Field(
        default_factory=list,
        description="grounding terms solved for the anchor T_W_I; none: the task frame itself",
    )
    tolerance: Literal["tight", "medium", "loose"] = Field(
        "tight", description="the grounding solver's tolerance level"
    )


# ---------------------------------------------------------------------------------------
# F: frames and grounding sources
# ---------------------------------------------------------------------------------------

GroundingSource = Literal[
    "calibrated_fixture", "template", "estimated", "keypoints", "current_pose"
]


class StageFrames(StrictModel):
    """F^k: the task frame I, the tool frame moved onto it, and where I's pose comes from.

    ``task_frame`` defaults to the stage target; ``current_pose`` grounding anchors I at
    the TCP pose the stage starts from (lift, retreat). ``tool`` is the frame the nominal
    motion drives onto the task frame: ``tcp`` or a part of the held object.
    """

    task_frame: FrameRef | None = Field(
        None, description="the task frame I (<object>.<part>); absent: the stage's target"
    )
    tool: FrameRef = Field(
        "tcp", description="the frame moved onto I: tcp, or a part of the held object"
    )
    grounding: GroundingSource = Field(
        "calibrated_fixture",
        description="where I's pose comes from: the scene's source kinds, keypoints, or "
        "current_pose (the TCP when the stage starts)",
    )


# ---------------------------------------------------------------------------------------
# E: execution template
# ---------------------------------------------------------------------------------------

#: The motion package's templates plus ``keypoint_track`` (tracks lifted by the compiler).
TemplateName = Literal[MotionTemplateName, "keypoint_track"]
DwellLevel = Literal["short", "medium", "long"]


class ExecutionParams(StrictModel):
    """Geometric parameters of a template (metres). Timing comes from the calibration."""

    standoff_m: MotionLength | None = Field(
        None, description="end this far back from the task frame along its -z, m"
    )
    overshoot_m: MotionLength | None = Field(
        None, description="guarded_descent: go on this far past the goal along +z, m"
    )
    depth_m: MotionLength | None = Field(
        None,
        description="insertion: how far past the mouth along +z; place, press: where "
        "the contact is expected, m",
    )
    height_m: MotionLength | None = Field(None, description="lift: how far up, m")
    clearance_m: MotionLength | None = Field(
        None, description="transfer: the clearance above the higher of start and goal, m"
    )
    retreat_m: MotionLength | None = Field(
        None, description="release_retreat: how far to back off along -z, m"
    )
    press_depth_m: MotionLength | None = Field(
        None,
        description="press_and_hold: how far past the contact to press, m (0: to the "
        "force target; absent: the calibration's overshoot)",
    )
    region_m: Annotated[list[PositiveMotionLength], Field(min_length=2, max_length=2)] | None = (
        Field(None, description="coverage: the rectangle [x, y] to cover, m")
    )
    lane_spacing_m: PositiveMotionLength | None = Field(
        None, description="coverage: the distance between lanes, m"
    )
    search: SearchPattern = Field(
        "none", description="insertion: a search superimposed on the motion"
    )
    pattern: Literal["zigzag", "spiral"] = Field(
        "zigzag", description="coverage: the lanes' pattern"
    )
    dwell: DwellLevel | None = Field(
        None, description="press_and_hold: how long to hold (a calibration level)"
    )
    track_file: Annotated[str, Field(min_length=1, max_length=256)] | None = Field(
        None, description="keypoint_track: a track file relative to the task file's folder"
    )

    @model_validator(mode="after")
    def _coverage_path(self) -> "ExecutionParams":
        if self.region_m is not None and self.lane_spacing_m is not None:
            lx, ly = self.region_m
            path_m = lx * ly / self.lane_spacing_m + lx + ly  # lanes x length, plus turns
            if path_m > MAX_STAGE_PATH_M:
                raise ValueError(
                    f"a coverage of {lx:g} m x {ly:g} m at {self.lane_spacing_m:g} m lanes is "
                    f"a {path_m:.3g} m path, more than the {MAX_STAGE_PATH_M:g} m one stage may "
                    "move; use a wider lane_spacing_m or a smaller region_m"
                )
        return self


class Execution(StrictModel):
    """E^k: which built-in motion template runs, under which controller profile, how fast."""

    template: TemplateName = Field(description="the built-in motion template")
    controller_profile: ControllerProfileId = Field(
        description="the controller profile (costream profiles): gains from the calibration"
    )
    speed: SpeedLevel = Field("medium", description="a speed level of the calibration")
    params: ExecutionParams = Field(
        default_factory=ExecutionParams, description="the template's geometric parameters"
    )


# ---------------------------------------------------------------------------------------
# G and R: guards and recovery
# ---------------------------------------------------------------------------------------

SuccessPredicate = Literal[
    "motion_done",
    "contact_made",
    "depth_reached",
    "object_in_gripper",
    "released",
    "force_reached",
]
FailureGuard = Literal[
    "excess_force",
    "excess_torque",
    "no_progress",
    "slip",
    "joint_limit",
    "timeout",
    "lost_track",
    "grasp_lost",
]
RecoveryAction = Literal["back_off_retry", "search_retry", "reground", "safe_stop"]


class Guards(StrictModel):
    """G^k: the guard profile (numbers) and which predicates end the stage."""

    profile: GuardProfileId = Field(
        description="the guard profile (costream profiles): force limits and timeouts"
    )
    success: Annotated[list[SuccessPredicate], Field(min_length=1)] = Field(
        default_factory=lambda: ["motion_done"],
        description="the stage succeeds when all of these hold",
    )
    failure: list[FailureGuard] = Field(
        default_factory=lambda: ["timeout"], description="the guards that fail the stage"
    )


class RecoveryRule(StrictModel):
    """R^k: what to do when a failure guard fires. Retry counts come from the calibration."""

    on: FailureGuard = Field(description="the failure guard this rule answers")
    action: RecoveryAction = Field(
        description=(
            "back_off_retry: back off and retry in place; search_retry: back off and retry "
            "at the next point of a lateral search about the anchor (a cavity target, a "
            "held part; steps of the cavity's capture range); reground: re-observe, re-solve "
            "the anchor, back off and retry; safe_stop: hold and end the task"
        )
    )


# ---------------------------------------------------------------------------------------
# C^k: composition
# ---------------------------------------------------------------------------------------

CompositionFrame = Literal["task", "tool", "world"]


class Ownership(StrictModel):
    """O^k: which behavior owns which axis of the composition frame.

    ``motion``: the predictive behavior's nominal motion; ``residual``: the reactive
    behavior's tactile residual (admitted only here); ``force``: the force loop.
    """

    motion: list[AxisRef] = Field(
        default_factory=lambda: ["all"], description="axes the nominal motion drives"
    )
    residual: list[AxisRef] = Field(
        default_factory=list, description="axes the tactile residual may correct"
    )
    force: list[AxisRef] = Field(
        default_factory=list,
        description="axes the force loop owns; a controller's force target needs its axis here",
    )


class Fallback(StrictModel):
    """H^k: what the composer does when a component is missing or stale."""

    anchor: Literal["hold_last", "safe_stop"] = Field(
        "hold_last", description="when the anchor is missing or stale"
    )
    motion: Literal["hold_pose", "safe_stop"] = Field(
        "hold_pose", description="when the nominal motion is missing"
    )
    residual: Literal["zero", "hold_last"] = Field(
        "zero", description="when the tactile residual is missing or stale"
    )


class Composition(StrictModel):
    """C^k = (composition frame, axis ownership, residual bounds, fallback)."""

    frame: CompositionFrame = Field("task", description="the frame whose axes the ownership names")
    ownership: Ownership = Field(
        default_factory=Ownership, description="which behavior drives which axis"
    )
    residual_bounds: Literal["none", "tight", "medium", "loose"] = Field(
        "none", description="the tactile residual's bounds (a calibration level)"
    )
    fallback: Fallback = Field(
        default_factory=Fallback, description="what to do when a component is missing"
    )


GripperAction = Literal["keep", "open", "close"]


# ---------------------------------------------------------------------------------------
# Stage kinds
# ---------------------------------------------------------------------------------------


class StageBase(StrictModel):
    """Fields every stage has. Subclasses fix ``kind`` and which fields are required."""

    name: Identifier = Field(description="the stage's name, unique in the task")
    description: str = Field("", description="free text for the reader")
    objective: Objective = Field(description="Φ: the relation to achieve and its grounding")
    frames: StageFrames = Field(
        default_factory=StageFrames, description="F: the task frame, the tool, the grounding"
    )
    execution: Execution = Field(description="E: the motion template, controller and speed")
    guards: Guards = Field(description="G: the guard profile and the success/failure predicates")
    recovery: Annotated[list[RecoveryRule], Field(max_length=MAX_RECOVERY_RULES)] = Field(
        default_factory=list, description="R: what to do when a failure guard fires"
    )
    composition: Composition = Field(
        default_factory=Composition,
        description="C: axis ownership, residual bounds and fallback of the composer",
    )
    gripper: GripperAction = Field(
        "keep", description="what the hand does in this stage: keep, open or close"
    )

    @model_validator(mode="after")
    def _kind_rules(self) -> "StageBase":
        rules = STAGE_KINDS[self.kind]  # type: ignore[attr-defined]
        if self.execution.template not in rules["templates"]:
            raise ValueError(
                f"stage kind '{self.kind}' cannot use template '{self.execution.template}'; "  # type: ignore[attr-defined]
                f"valid: {', '.join(rules['templates'])}"
            )
        if rules.get("gripper") and self.gripper not in (rules["gripper"], "keep"):
            raise ValueError(
                f"stage kind '{self.kind}' cannot command gripper '{self.gripper}'"  # type: ignore[attr-defined]
            )
        return self


#: Per kind: is a ``target`` required, is a held-object ``tool`` frame needed, allowed templates.
STAGE_KINDS: dict[str, dict[str, Any]] = {
    "move_free": {"target": True, "templates": ("min_jerk_to", "transfer", "keypoint_track")},
    "pre_grasp": {"target": True, "templates": ("min_jerk_to", "transfer")},
    "grasp": {
        "target": True,
        # lift: a pinch that rises off the surface it touched before it closes
        "templates": ("guarded_descent", "min_jerk_to", "hold", "lift"),
        "gripper": "close",
    },
    "lift": {"target": False, "templates": ("lift",)},
    "transfer": {"target": True, "templates": ("transfer", "min_jerk_to", "keypoint_track")},
    "approach": {"target": True, "templates": ("min_jerk_to", "guarded_descent", "keypoint_track")},
    "insert": {"target": True, "templates": ("insertion", "keypoint_track")},
    "press": {"target": True, "templates": ("press_and_hold", "guarded_descent")},
    "place": {"target": True, "templates": ("guarded_descent", "min_jerk_to")},
    "wipe": {"target": True, "templates": ("coverage",)},
    "release": {"target": False, "templates": ("release_retreat", "hold"), "gripper": "open"},
    "retreat": {"target": False, "templates": ("release_retreat", "min_jerk_to", "lift")},
    "home": {"target": False, "templates": ("min_jerk_to",)},
}
StageKind = Literal[
    "move_free",
    "pre_grasp",
    "grasp",
    "lift",
    "transfer",
    "approach",
    "insert",
    "press",
    "place",
    "wipe",
    "release",
    "retreat",
    "home",
]
CONTACT_KINDS = ("grasp", "approach", "insert", "press", "place", "wipe")


def _make_stage_model(kind: str) -> type[StageBase]:
    rules = STAGE_KINDS[kind]
    fields: dict[str, Any] = {
        "kind": (Literal[kind], Field(description="the stage kind"))  # type: ignore[valid-type]
    }
    doc = "the frame the stage acts on (<object>.<part>)"
    fields["target"] = (
        (FrameRef, Field(description=doc))
        if rules["target"]
        else (FrameRef | None, Field(None, description=doc + "; this kind needs none"))
    )
    camel = "".join(p.capitalize() for p in kind.split("_")) + "Stage"
    model_doc = (
        f"A stage of kind '{kind}': motion template {' or '.join(rules['templates'])}"
        + (f"; its gripper may {rules['gripper']}" if rules.get("gripper") else "")
        + ("; it names a target." if rules["target"] else "; no target.")
    )
    return create_model(camel, __base__=StageBase, __doc__=model_doc, **fields)


STAGE_MODELS: dict[str, type[StageBase]] = {k: _make_stage_model(k) for k in STAGE_KINDS}

_STAGE_UNION = functools.reduce(operator.or_, STAGE_MODELS.values())
Stage = Annotated[_STAGE_UNION, Field(discriminator="kind")]  # type: ignore[valid-type]

__all__ = ["STAGE_KINDS", "AxisName", "PositiveFloat", "Stage", "StageBase", "Weight"]
