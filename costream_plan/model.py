"""The typed plan: the one definition of ``plan.json`` (strict, frozen pydantic models).

Who writes it and who reads it: the compiler (``costream compile``) builds a :class:`Plan`
from a task file, seals it (sha256 over its canonical JSON, :mod:`costream_plan.io`) and
writes it; the runtime (``costream run``) reads the file back into the same model, checks it
against the safety envelope it ships with, and reads attributes — never string keys.
``specs/plan.schema.json`` is generated from :class:`Plan` (``costream schema plan``).

Every number is a finite float (NaN and infinities are refused); every vocabulary is a
Literal; unknown keys are refused (``extra="forbid"``), except inside the Scene Summary's
object records, whose geometry and affordance parameters grow with the scene schema. Axis
vectors are in the order ``x y z rx ry rz`` of the stage's composition frame.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field

PLAN_SCHEMA_VERSION = "costream.plan/2"

AXES = ("x", "y", "z", "rx", "ry", "rz")

Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Vec3 = tuple[Finite, Finite, Finite]
Quat = tuple[Finite, Finite, Finite, Finite]
Vec6 = tuple[Finite, Finite, Finite, Finite, Finite, Finite]
Vec7 = tuple[Finite, Finite, Finite, Finite, Finite, Finite, Finite]
NonNeg6 = tuple[NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg]
Positive6 = tuple[Positive, Positive, Positive, Positive, Positive, Positive]
Mask6 = tuple[bool, bool, bool, bool, bool, bool]
AxisName = Literal["x", "y", "z", "rx", "ry", "rz"]
Sha256 = Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
Name = Annotated[str, Field(min_length=1, max_length=200)]


class Packet(BaseModel):
    """Base of every plan model: strict types, frozen, no unknown keys."""

    model_config = ConfigDict(strict=True, frozen=True, extra="forbid")


class Pose(Packet):
    """A pose ``T_a_b``: position (m) and unit quaternion ``wxyz``."""

    pos: Vec3
    quat_wxyz: Quat

    def to_se3(self):  # type: ignore[no-untyped-def]  (SE3 imported lazily: numpy)
        from costream_plan.se3 import SE3

        return SE3.from_pos_quat(self.pos, self.quat_wxyz)


# ---- platform -----------------------------------------------------------------------------
class GripperCalibration(Packet):
    """The hand as calibrated: widths (m), forces (N), and how it is commanded
    (``franka::Gripper::move``/``grasp`` speed, m/s, and grasp tolerance, m)."""

    open_width_m: Positive
    grasp_force_n: Positive
    release_force_n: Positive
    holding_min_width_m: NonNeg
    speed_mps: Positive
    grasp_epsilon_m: NonNeg
    #: the closing speed once the fingers are ``preshape_clearance_m`` from the part's
    #: expected width (None: the whole grasp at ``speed_mps``)
    grasp_speed_mps: Positive | None = None
    preshape_clearance_m: Positive | None = None


class Platform(Packet):
    """Which robot and calibration the plan was compiled for. The runtime's own safety
    envelope, never these figures, bounds what it commands."""

    id: Name
    calibration_sha256: Sha256
    control_rate_hz: Positive
    gripper: GripperCalibration


# ---- scene (the Scene Summary the plan was compiled from) --------------------------------
class SceneRecord(BaseModel):
    """Scene records keep the scene schema's extensible parameters (geometry sizes,
    affordance dimensions, surface relief) as the compiler validated them."""

    model_config = ConfigDict(strict=True, frozen=True, extra="allow")


class Grasp(Packet):
    id: Name
    pose: Pose
    #: the Scene Summary's grip force for this grasp, N (None: the platform's)
    force_n: NonNeg | None = None


class Affordance(SceneRecord):
    id: Name
    type: Name
    pose: Pose


class SceneObject(SceneRecord):
    id: Name
    pose: Pose
    fixed: bool
    grasps: tuple[Grasp, ...]
    affordances: tuple[Affordance, ...]


class SceneFrame(Packet):
    id: Name
    T_W_frame: Pose


class Predicate(Packet):
    relation: Name
    args: tuple[Name, ...]


class RobotState(Packet):
    q: Vec7
    gripper_width: NonNeg
    held_object: Name | None


class Scene(Packet):
    objects: tuple[SceneObject, ...]
    frames: tuple[SceneFrame, ...]
    predicates: tuple[Predicate, ...]
    robot: RobotState

    def grasp_of(self, ref: str | None) -> tuple[SceneObject | None, Grasp | None]:
        """The object and the grasp ``<object>.<grasp>`` names (None where either is not
        in the scene)."""
        obj_id, _, part = (ref or "").partition(".")
        obj = next((o for o in self.objects if o.id == obj_id), None)
        return obj, next((g for g in (obj.grasps if obj else ()) if g.id == part), None)


# ---- grounding (the semantic behavior's stored problem) ----------------------------------
class TargetRef(Packet):
    """A target relative to an object (``object`` null: a world-fixed frame)."""

    object: Name | None
    T_obj_target: Pose


class _Term(Packet):
    weight: Positive
    target: TargetRef


class FrameAlignTerm(_Term):
    type: Literal["frame_align"]


class PointAlignTerm(_Term):
    type: Literal["point_align"]
    point_I: Vec3
    point_target: Vec3


class AxisAlignTerm(_Term):
    type: Literal["axis_align"]
    axis_I: Literal["x", "y", "z"]
    target_axis: Literal["x", "y", "z"]
    sign_aware: bool


class OrientationAlignTerm(_Term):
    type: Literal["orientation_align"]
    free_axis: Literal["x", "y", "z"] | None
    #: the free turn lands on a multiple of this (the target cavity's turn symmetry)
    turn_symmetry_deg: Annotated[float, Field(gt=0, le=360)] | None = None


class StandoffTerm(_Term):
    type: Literal["standoff"]
    point_I: Vec3
    point_target: Vec3
    axis: Literal["x", "y", "z", "-x", "-y", "-z"]
    distance_m: Finite


class PointOnPlaneTerm(_Term):
    type: Literal["point_on_plane"]
    point_I: Vec3


GroundingTerm = Annotated[
    Union[  # noqa: UP007  (a discriminated union needs the explicit form)
        FrameAlignTerm,
        PointAlignTerm,
        AxisAlignTerm,
        OrientationAlignTerm,
        StandoffTerm,
        PointOnPlaneTerm,
    ],
    Field(discriminator="type"),
]


class TermValue(Packet):
    name: Name
    units: str
    value: Finite
    weight: Finite


class Grounding(Packet):
    """How the anchor ``T_W_I`` was grounded, and the problem ``reground`` solves again."""

    frame: Name | None
    source: Name
    method: Name
    converged: bool
    cost: Finite
    iterations: Annotated[int, Field(ge=0)]
    tolerance: NonNeg
    problem: tuple[GroundingTerm, ...]
    terms: tuple[TermValue, ...]


# ---- predictive behavior -----------------------------------------------------------------
class Motion(Packet):
    """The nominal motion ``T_I_traj(t)``: samples in the task frame (see
    :class:`costream_plan.trajectory.SampledTrajectory`), and figures for review."""

    template: Name
    speed: Name | None = None
    duration_s: NonNeg
    path_length_m: NonNeg
    peak_linear_speed_mps: NonNeg
    peak_angular_speed_radps: NonNeg
    t: Annotated[tuple[Finite, ...], Field(min_length=1)]
    pos: Annotated[tuple[Vec3, ...], Field(min_length=1)]
    quat_wxyz: Annotated[tuple[Quat, ...], Field(min_length=1)]


# ---- composition -------------------------------------------------------------------------
class Ownership(Packet):
    """O^k: the axes of the composition frame each behavior drives."""

    motion: tuple[AxisName, ...]
    residual: tuple[AxisName, ...]
    force: tuple[AxisName, ...]

    def mask(self, behavior: Literal["motion", "residual", "force"]) -> tuple[bool, ...]:
        owned = set(getattr(self, behavior))
        return tuple(a in owned for a in AXES)


class Fallback(Packet):
    anchor: Literal["hold_last", "safe_stop"]
    motion: Literal["hold_pose", "safe_stop"]
    residual: Literal["zero", "hold_last"]


class Staleness(Packet):
    anchor: Positive
    motion: Positive
    residual: Positive


class ResidualRate(Packet):
    translation_mps: NonNeg
    rotation_radps: NonNeg


class Composition(Packet):
    """C^k: composition frame, ownership, fallback, staleness and the residual's slew."""

    frame: Literal["task", "tool", "world"]
    owned: Ownership
    fallback: Fallback
    staleness_s: Staleness
    #: how fast the applied residual may change; null: stepped in at once (the runtime's
    #: envelope refuses that on a robot: a stepped residual can break a grasp loose)
    residual_rate: ResidualRate | None


# ---- controller --------------------------------------------------------------------------
class Admittance(Packet):
    """Position-based admittance ``M a + D v + K x = F_ext + F_target`` per axis."""

    mass: Positive6
    damping: NonNeg6
    stiffness: NonNeg6
    max_correction: NonNeg6
    #: wrench the loop ignores per axis (the estimate's uncertainty; N, N m); the runtime
    #: applies it on axes without a force target only
    deadband: NonNeg6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class ErrorClip(Packet):
    translation_m: Positive
    rotation_rad: Positive


class TrackingIntegral(Packet):
    """Integral action on the impedance's pose error (friction and payload errors leave the
    arm short of its command): the error is integrated at ``rate_per_s`` x the stiffness of
    each axis of the composition frame into a wrench bounded by ``max_force_n`` /
    ``max_torque_nm``, on every axis but a force target's; frozen while the estimated
    contact force exceeds ``freeze_force_n``. All zero: none."""

    rate_per_s: NonNeg
    max_force_n: NonNeg
    max_torque_nm: NonNeg
    freeze_force_n: Positive


class Controller(Packet):
    """The compliant controller's gains. Admittance runs on the compliant axes the
    composition's force ownership gives to the force loop (when ``mode`` is admittance)."""

    profile: Name
    mode: Literal["impedance", "admittance"]
    frame: Literal["task", "tool", "world"]
    stiffness: NonNeg6
    damping: NonNeg6
    compliant_axes: Mask6
    admittance: Admittance
    force_target: Vec6
    error_clip: ErrorClip
    nullspace_stiffness: NonNeg
    nullspace_posture_q: Vec7
    integral: TrackingIntegral


class Bounds(Packet):
    """B^k: force, torque, residual and time bounds."""

    force_n: Positive
    torque_nm: Positive
    residual_translation_m: NonNeg
    residual_rotation_rad: NonNeg
    timeout_s: Positive
    no_progress_timeout_s: Positive | None
    no_progress_min_advance_m: NonNeg


# ---- guards ------------------------------------------------------------------------------
class MotionDone(Packet):
    type: Literal["motion_done"]
    pose_error_m: Positive
    settle_s: NonNeg


class ContactMade(Packet):
    type: Literal["contact_made"]
    force_n: Positive


class DepthReached(Packet):
    type: Literal["depth_reached"]
    depth_m: Finite
    tolerance_m: NonNeg
    #: contact localisation: the depth counts from where the part first touched the face,
    #: when that touch came within this of the mouth plane (a search that puts the part on
    #: the face first); None: from the anchor's mouth
    touch_window_m: NonNeg | None = None
    #: the force along the progress axis that is a touch
    touch_force_n: Positive | None = None


class ObjectInGripper(Packet):
    type: Literal["object_in_gripper"]
    min_width_m: NonNeg


class Released(Packet):
    type: Literal["released"]
    min_width_m: NonNeg


class ForceReached(Packet):
    type: Literal["force_reached"]
    force_n: Positive
    fraction: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)]


SuccessGuard = Annotated[
    Union[MotionDone, ContactMade, DepthReached, ObjectInGripper, Released, ForceReached],  # noqa: UP007
    Field(discriminator="type"),
]


class _Failure(Packet):
    #: added by the compiler to every stage (timeout, joint limit), not listed in the spec
    implicit: bool = False


class ExcessForce(_Failure):
    type: Literal["excess_force"]
    force_n: Positive


class ExcessTorque(_Failure):
    type: Literal["excess_torque"]
    torque_nm: Positive


class NoProgress(_Failure):
    type: Literal["no_progress"]
    timeout_s: Positive | None
    min_advance_m: NonNeg


class Slip(_Failure):
    type: Literal["slip"]
    translation_m: Positive
    rotation_rad: Positive


class JointLimit(_Failure):
    type: Literal["joint_limit"]
    margin_rad: NonNeg


class Timeout(_Failure):
    type: Literal["timeout"]
    timeout_s: Positive


class LostTrack(_Failure):
    type: Literal["lost_track"]


class GraspLost(_Failure):
    type: Literal["grasp_lost"]
    min_width_m: NonNeg


FailureGuard = Annotated[
    Union[  # noqa: UP007
        ExcessForce, ExcessTorque, NoProgress, Slip, JointLimit, Timeout, LostTrack, GraspLost
    ],
    Field(discriminator="type"),
]


class Guards(Packet):
    """G^k: success predicates (any one ends the stage) and failure conditions."""

    success: Annotated[tuple[SuccessGuard, ...], Field(min_length=1)]
    failure: tuple[FailureGuard, ...]

    def failure_types(self) -> set[str]:
        return {g.type for g in self.failure}


RecoveryTrigger = Literal[
    "excess_force", "excess_torque", "no_progress", "slip", "timeout", "lost_track",
    "grasp_lost", "joint_limit",
]  # fmt: skip


class SafeStop(Packet):
    on: RecoveryTrigger
    action: Literal["safe_stop"]


class BackOffRetry(Packet):
    on: RecoveryTrigger
    action: Literal["back_off_retry", "reground"]
    max_retries: Annotated[int, Field(ge=0)]
    back_off_m: NonNeg


class LateralSearch(Packet):
    """Where a ``search_retry`` tries next: the k-th retry shifts the stage's anchor by
    ``step_m · (+1, -1, +2, -2, ...)[k-1]`` along ``axis_I`` (a unit vector of the task
    frame's x-y plane, across the insertion axis)."""

    axis_I: Vec3
    step_m: Positive


class SearchRetry(Packet):
    """Back off and retry at the next point of a lateral search about the anchor (a part
    whose in-hand position is not known along one axis finds the cavity's mouth)."""

    on: RecoveryTrigger
    action: Literal["search_retry"]
    max_retries: Annotated[int, Field(ge=0)]
    back_off_m: NonNeg
    search: LateralSearch


RecoveryRule = Annotated[
    Union[SafeStop, BackOffRetry, SearchRetry],  # noqa: UP007
    Field(discriminator="action"),
]


class GripperCommand(Packet):
    """What the hand does at the start of the stage (``keep``: nothing)."""

    command: Literal["keep", "open", "close"]
    width_m: NonNeg | None = None
    force_n: Positive | None = None


class HeldObject(Packet):
    id: Name
    grasp: Name
    T_obj_tcp: Pose


class Stage(Packet):
    """One stage packet U^k: frames, anchor, motion, controller, bounds, guards, recovery."""

    index: Annotated[int, Field(ge=0)]
    name: Name
    kind: Name
    relation: Name
    description: str
    target: Name | None
    task_frame: Name | None
    tool: Name
    T_tool_tcp: Pose
    anchor: Pose
    start_tcp_W: Pose
    goal_tool_I: Pose
    goal_tcp_W: Pose
    grounding: Grounding
    motion: Motion
    composition: Composition
    controller: Controller
    bounds: Bounds
    guards: Guards
    recovery: tuple[RecoveryRule, ...]
    gripper: GripperCommand
    held_object: HeldObject | None


class Plan(Packet):
    """A frozen control plan: everything the runtime needs, nothing that points back to YAML."""

    schema_version: Literal["costream.plan/2"]
    compiler_version: Name
    plan_sha256: Sha256
    platform: Platform
    instruction: str
    sources: dict[str, Sha256]
    scene: Scene
    stages: Annotated[tuple[Stage, ...], Field(min_length=1)]

    def stage_names(self) -> list[str]:
        return [s.name for s in self.stages]
