"""The lint rules: stable IDs, severities, explanations, and one check function each.

A rule looks at a loaded, schema-valid task (:class:`~costream_compiler.loader.LoadedTask`)
and yields :class:`Finding` objects. IDs never change meaning; new rules get new IDs.

``CS000`` (unreadable input) and ``CS100`` (schema or load error) are not checks of their
own: the runner turns load failures into them. ``CS101`` also receives the loader's
unknown-reference and frame-cycle errors.

``CS115``/``CS116`` come from compiling the task (:mod:`costream_compiler.lint.compiled`);
``CS117``/``CS118`` are in :mod:`costream_compiler.lint.force_rules`, ``CS119`` in
:mod:`costream_compiler.lint.pose_rules`.

Controller/guard compatibility (``CS102``), one row per controller profile:

==================== ============================================================
controller profile   guard profiles it may run under
==================== ============================================================
free_space           delicate_placement, rigid_insertion, high_force_locking
guarded_approach     delicate_placement, rigid_insertion, high_force_locking
compliant_insertion  delicate_placement, rigid_insertion, high_force_locking
high_force_press     high_force_locking
force_press          rigid_insertion, high_force_locking
surface_wiping       surface_wiping
==================== ============================================================

Why: ``surface_wiping`` guards disable the no-progress timeout and expect sustained
contact, which only the wiping controller's force band provides; any other guard's
no-progress timeout trips during a wipe (the wipe makes no progress along z by design).
``high_force_press`` commands a normal force (18 N on the Panda) over the force limit of
``delicate_placement`` (10 N) and close to those of ``rigid_insertion`` and
``surface_wiping`` (25 and 20 N), which the press's contact transient crosses, so the guard
would stop the press it is meant to watch; likewise ``force_press``'s 10 N target reaches
``delicate_placement``'s 10 N limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Literal

from costream_compiler.errors import SourceLocation
from costream_compiler.loader import LoadedTask
from costream_compiler.schema.common import AXES, expand_axes
from costream_compiler.schema.stage import CONTACT_KINDS

Severity = Literal["error", "warning"]


@dataclass(frozen=True)
class Rule:
    """A lint rule's identity and documentation."""

    id: str
    name: str
    severity: Severity
    summary: str
    explanation: str


@dataclass
class Finding:
    """One problem found in one file. ``stage_line``: first line of the stage it is in;
    ``end_column`` and ``source_line`` place the caret under the value in the text
    output; ``suggestion``: the valid choice a misspelt ID or key was probably meant as."""

    rule: str
    severity: Severity
    message: str
    file: str
    line: int | None = None
    column: int | None = None
    path: str = ""
    stage_line: int | None = None
    extra: dict[str, str] = field(default_factory=dict)
    end_column: int | None = None
    source_line: str | None = field(default=None, repr=False)
    suggestion: str | None = None

    @property
    def location(self) -> SourceLocation:
        return SourceLocation(
            self.file, self.line, self.column, self.path, self.end_column, self.source_line
        )

    def as_json(self) -> dict[str, object]:
        return {
            "rule": self.rule,
            "severity": self.severity,
            "message": self.message,
            "file": self.file,
            "line": self.line,
            "column": self.column,
            "path": self.path,
            "suggestion": self.suggestion,
        }


RULES: dict[str, Rule] = {
    r.id: r
    for r in [
        Rule(
            "CS000",
            "unreadable-input",
            "error",
            "the file cannot be read as YAML text",
            "The path does not exist, is binary or not UTF-8, is empty or too large, or is "
            "not valid YAML. Nothing else can be checked; `costream lint` exits with code 2.",
        ),
        Rule(
            "CS100",
            "schema-error",
            "error",
            "the task does not match the task-file schema",
            "A field is missing, unknown, of the wrong type or outside its vocabulary, or a "
            "cross-reference check failed (duplicate names, a held object that is not in the "
            "scene). The message names the YAML path and the valid choices. Run `costream "
            "schema task` for the schema.",
        ),
        Rule(
            "CS101",
            "unknown-or-unreachable-frame",
            "error",
            "a frame reference names nothing, or cannot be reached at that stage",
            "Every `target`, `frames.task_frame`, `frames.tool` and residual `target` must name "
            "`world`, a scene frame, an object or `<object>.<grasp|affordance>`, and scene frames "
            "must not form a parent cycle. A reference is also unreachable when (a) the stage's "
            "tool frame belongs to an object that is not in the hand when the stage starts "
            "(nothing moves it with the TCP), or (b) the target lies farther from the shoulder "
            "than the arm's fully stretched length (sum of the platform's DH link lengths, "
            "flange and TCP offset), so no configuration reaches it.",
        ),
        Rule(
            "CS102",
            "profile-contradiction",
            "error",
            "the stage's controller profile and guard profile contradict each other",
            "Guard profiles are written for a kind of contact. Allowed pairs: free_space, "
            "guarded_approach and compliant_insertion under delicate_placement, rigid_insertion "
            "or high_force_locking; high_force_press only under high_force_locking (its force "
            "target reaches every other guard's force limit, so the guard would stop the "
            "press); force_press only under rigid_insertion or high_force_locking (its force "
            "target reaches delicate_placement's limit); surface_wiping control only under the "
            "surface_wiping guard and that guard "
            "only with surface_wiping control (the wiping guard disables the no-progress "
            "timeout and expects sustained contact; other guards' no-progress timeouts trip "
            "during a wipe, which makes no progress along z by design).",
        ),
        Rule(
            "CS103",
            "unowned-compliant-axis",
            "warning",
            "an axis the controller makes compliant is owned by no behavior",
            "The controller profile's compliant axes give way to contact; some behavior (the "
            "nominal motion, the tactile residual or the force loop) must own each of them in "
            "`composition.ownership`, or the axis drifts with nothing commanding it. Add the "
            "axis to an owner or pick a controller profile that holds it stiff.",
        ),
        Rule(
            "CS104",
            "residual-on-stiff-axis",
            "error",
            "a tactile residual is admitted on an axis the controller holds stiff",
            "`composition.ownership.residual` admits the reactive behavior's correction on an "
            "axis that the controller profile does not list as compliant. A stiff axis fights "
            "the correction: the residual either does nothing or loads the part against the "
            "fixture. Admit the residual only on the profile's compliant axes (e.g. lateral, "
            "roll, pitch under compliant_insertion).",
        ),
        Rule(
            "CS105",
            "contact-stage-unguarded",
            "error",
            "a contact stage has no force failure guard or no recovery rule",
            "Stages of kind grasp, approach, insert, press, place and wipe touch the world. "
            "Each must watch a force failure guard (`excess_force` or `excess_torque` in "
            "`guards.failure`; the implicit timeout does not see contact) and say what to do "
            "when a guard fires (at least one `recovery` rule).",
        ),
        Rule(
            "CS106",
            "residual-beyond-limit",
            "error",
            "residual bounds exceed the platform's calibrated residual limit",
            "`composition.residual_bounds` picks a level whose numbers (translation m, rotation "
            "rad) come from the platform calibration's `residual_bounds`; they must stay within "
            "the calibration's `residual_limit`, the largest tactile correction the platform "
            "was calibrated to absorb. The compiler refuses a calibration whose own levels break "
            "this, but a calibration edited or loaded from elsewhere is caught here per stage. "
            "Pick a tighter level.",
        ),
        Rule(
            "CS107",
            "gripper-order",
            "error",
            "gripper commands out of order (release before grasp, grasp while holding)",
            "The gripper state is followed through the stages from `robot.held_object`: a "
            "stage that closes the gripper (a grasp) while an object is held, or opens it (a "
            "release) while nothing is held, is out of order.",
        ),
        Rule(
            "CS108",
            "unused-object",
            "warning",
            "an object of the scene is never used",
            "No stage references the object (target, task frame, tool, residual target), no "
            "predicate mentions it and the robot does not hold it. A leftover object usually "
            "means a stage targets the wrong object; remove it or reference it.",
        ),
        Rule(
            "CS109",
            "recovery-for-unwatched-guard",
            "warning",
            "a recovery rule handles a failure guard the stage does not watch",
            "`recovery[].on` names a failure guard missing from `guards.failure` (timeout and "
            "joint_limit are always watched), so the rule can never fire. Add the guard or "
            "remove the rule.",
        ),
        Rule(
            "CS110",
            "residual-bounds-mismatch",
            "warning",
            "residual ownership and residual bounds disagree",
            "A residual is admitted on some axes but `composition.residual_bounds` is `none` "
            "(a zero bound: the residual is always clipped away), or bounds are set while no "
            "axis admits a residual (the bounds never apply).",
        ),
        Rule(
            "CS111",
            "force-target-unreachable",
            "error",
            "the controller's force target exceeds what its impedance can exert",
            "The Cartesian impedance clips the pose error (`error_clip` of the platform "
            "calibration), so along an axis it can exert at most stiffness x clip — however far "
            "the admittance loop pushes the command. A force target above that is never "
            "reached: `force_reached` never fires and the stage times out. Pick a controller "
            "profile whose stiffness on the force axis can exert the target (e.g. "
            "`force_press`), or a lower target.",
        ),
        Rule(
            "CS112",
            "untrackable-tactile-surface",
            "warning",
            "a stage asks for a tactile residual on a part the sensor cannot track",
            "The tactile residual tracks in-hand slip on the GelSight's image, which must show "
            "something that moves with the part: declared `surface` relief or an edge of the "
            "part. Held this way, the pad presses a smooth flat face that covers the whole gel "
            "window, so in-plane slip is unobservable and the runtime runs the stage without "
            "a residual. Declare the face's relief (`surface: {relief: knurl, ...}`), grasp "
            "the part nearer an edge, or give the residual axes to another behavior.",
        ),
        Rule(
            "CS113",
            "unresolvable-surface-relief",
            "warning",
            "a declared surface relief is finer than the tactile sensor resolves",
            "The GelSight Mini samples the gel every 0.0634 mm and its elastomer blurs "
            "detail over ~0.1 mm, so a relief whose period is under 0.5 mm (8 pixels) or "
            "whose depth is under 0.005 mm reaches the image as noise: the part is, for "
            "tracking, smooth. Declare the relief as measured, or `relief: smooth`.",
        ),
        Rule(
            "CS114",
            "infeasible-scene",
            "error",
            "the scene cannot exist or be built as described",
            "The Scene Summary is well formed but physically impossible or beyond the "
            "simulated world (the same checks `costream compile` makes, "
            "costream_compiler/feasibility.py): an object inside the table or inside another "
            "object, a grasp across a part wider than the gripper opens, a start configuration "
            "outside the joint limits, a cavity the world cannot cut (a tilted "
            "bore, cavities of one box that overlap, one deeper than its body or without "
            "room for its wall), or a mesh path that is missing, outside the task's folder or "
            "not a mesh. Stage-level checks (reachability by IK, pegs against bores, stage "
            "durations) need the compiled plan and are made by `costream compile` only.",
        ),
        Rule(
            "CS115",
            "stage-infeasible",
            "error",
            "the compiler refuses a stage (a peg wider than its bore, a motion too long)",
            "`costream lint` compiles the task as `costream compile` does and reports what the "
            "compiler refuses in the stages: a held peg wider than the bore or slot it is "
            "inserted into, a stage whose motion is longer or slower than any stage may be, "
            "a target the stage cannot be grounded on, or any other located refusal of the "
            "stage compiler. A templated stage's finding is placed at the template parameter "
            "that wrote the field (or at the template call) and names the template line.",
        ),
        Rule(
            "CS116",
            "unreachable-pose",
            "error",
            "a stage needs a TCP pose or path the arm cannot take within its joint limits",
            "The compiler follows each compiled stage's motion with the platform's inverse "
            "kinematics (from the robot's start configuration, stage after stage) and refuses "
            "a TCP pose no configuration within the joint limits reaches, or a path that "
            "crosses the joint limits or the joint speeds the calibration allows. Often the target "
            "is farther than it looks, or the tool frame's z does not point along the "
            "progress direction (into the bore, onto the button), so the arm would have to "
            "turn the part over.",
        ),
        Rule(
            "CS117",
            "unowned-force-axis",
            "error",
            "the controller's force target is on an axis no behavior owns as force",
            "A controller profile with a force target (force_press, high_force_press, "
            "surface_wiping: z) pushes along that axis only where the stage's "
            "`composition.ownership.force` admits the force loop (`force: [progress]`). "
            "Without it the target is never pushed: `force_reached` never fires and the "
            "stage times out. Add the axis to `ownership.force`, or pick a controller "
            "profile without a force target.",
        ),
        Rule(
            "CS118",
            "limit-below-applied-force",
            "warning",
            "a stage's force limit is below the force the stage before it applies",
            "A stage that starts where the previous one pressed (its force target owned as "
            "force) begins with its wrench estimate tared at that force; leaving the "
            "contact changes the estimate by about the force applied, more when the press "
            "overshot its target. A force limit under 1.25 x the applied force trips on "
            "that change (a retreat under delicate_placement's 10 N after a 10 N press). "
            "Give the following stage a guard profile whose limit clears the applied force.",
        ),
        Rule(
            "CS119",
            "tool-against-progress",
            "warning",
            "with the tool frame on its target, the hand would point up",
            "A stage that moves a held part's tool frame onto a target lines the tool frame's "
            "z up with the target's z (into the bore, onto the button); held by its grasp, "
            "the part then puts the hand where the grasp says. When the hand's z would point "
            "up (more than 60 deg above the horizontal), the arm would have to turn the part "
            "over: the compiler refuses the stage as unreachable (CS116). Almost always the "
            "tool frame's z points into the part instead of out of its leading end "
            "(convention: a tip frame's z points out of the tip, the way the part moves).",
        ),
    ]
}

#: Rules whose checks follow the task from stage to stage (the gripper, the part in the
#: hand, the compile): not run on a task salvaged from schema errors by dropping stages.
WHOLE_TASK_RULES = {"CS101", "CS107", "CS108", "CS112", "CS115", "CS116", "CS118", "CS119"}

_LOOKALIKE = str.maketrans({"O": "0", "I": "1", "L": "1"})


def suggest_rule(given: str, ids: list[str] | None = None) -> str | None:
    """The rule ID a mistyped ``given`` was meant as, only when it is close: the same
    but for case or a letter typed for a look-alike digit (``CS1O4`` -> ``CS104``), else
    the one rule a single edit away (``CS1044`` -> ``CS104``). ``CS999`` is like no rule: None."""
    pool = list(RULES) if ids is None else ids
    g = given.strip().upper()
    if g[:2] == "CS":
        g = "CS" + g[2:].translate(_LOOKALIKE)
    if g in pool and g != given:
        return g
    near = [r for r in pool if _one_edit(r, g)]
    return near[0] if len(near) == 1 else None


def _one_edit(a: str, b: str) -> bool:
    """``a`` and ``b`` differ by one substitution, insertion or deletion."""
    if len(a) == len(b):
        return sum(x != y for x, y in zip(a, b, strict=True)) == 1
    if abs(len(a) - len(b)) != 1:
        return False
    short, long_ = sorted((a, b), key=len)
    return any(long_[:i] + long_[i + 1 :] == short for i in range(len(long_)))


_GUARDS_FOR: dict[str, tuple[str, ...]] = {
    "free_space": ("delicate_placement", "rigid_insertion", "high_force_locking"),
    "guarded_approach": ("delicate_placement", "rigid_insertion", "high_force_locking"),
    "compliant_insertion": ("delicate_placement", "rigid_insertion", "high_force_locking"),
    "high_force_press": ("high_force_locking",),
    "force_press": ("rigid_insertion", "high_force_locking"),
    "surface_wiping": ("surface_wiping",),
    "search_press": ("rigid_insertion", "high_force_locking"),
}
#: Controller profile -> guard profiles it may run under (the CS102 table).
GUARDS_FOR = _GUARDS_FOR


@dataclass
class LintContext:
    """What the checks see: the loaded task and where to report."""

    lt: LoadedTask
    #: compile the task too (``CS114``-``CS116`` from the compiler); off: the rules only
    compile: bool = True
    #: the task is what parsed of a file with schema errors (stages with errors dropped):
    #: rules that follow the task from stage to stage (:data:`WHOLE_TASK_RULES`) are off
    partial: bool = False

    def stage_where(self, k: int, *path: str | int) -> tuple[SourceLocation, int | None]:
        """Location of a stage field and the first line of its stage; a templated stage's
        field is placed at the template parameter that wrote it, else at the call."""
        return self.lt.stage_location(k, *path), self.lt.stage_location(k).line

    def finding(
        self,
        rule: str,
        msg: str,
        k: int | None,
        *path: str | int,
        loc: SourceLocation | None = None,
    ) -> Finding:
        stage_line = None
        if loc is None and k is not None:
            loc, stage_line = self.stage_where(k, *path)
        assert loc is not None
        return Finding(
            rule,
            RULES[rule].severity,
            msg,
            loc.file,
            loc.line,
            loc.column,
            loc.yaml_path,
            stage_line,
            end_column=loc.end_column,
            source_line=loc.source_line,
        )


Check = Callable[[LintContext], Iterator[Finding]]
CHECKS: list[Check] = []


def _check(fn: Check) -> Check:
    CHECKS.append(fn)
    return fn


def held_at_start(lt: LoadedTask) -> list[str | None]:
    """The object in the hand when each stage starts (following gripper commands)."""
    held = lt.task.scene.robot.held_object
    out = []
    for st in lt.task.stages:
        out.append(held)
        if st.gripper == "close" or st.kind == "grasp":  # type: ignore[attr-defined]
            target = st.target or ""  # type: ignore[attr-defined]
            held = target.partition(".")[0] or held
        elif st.gripper == "open":
            held = None
    return out


def _arm_reach_m(platform: str) -> float:
    from costream_compiler.profiles import load_calibration

    hw = load_calibration(platform).hardware
    return sum(abs(a) for a in hw.dh_a_m) + sum(hw.dh_d_m[1:]) + hw.flange_d_m + hw.tcp_offset_m


@_check
def check_frames(ctx: LintContext) -> Iterator[Finding]:
    """CS101 beyond the loader's checks: tool not in the hand, target out of reach."""
    from costream_compiler.frames import FrameResolver

    lt = ctx.lt
    res = FrameResolver(lt.task.scene)
    reach = _arm_reach_m(lt.task.platform)
    shoulder = (0.0, 0.0, 0.333)
    for k, (st, held) in enumerate(zip(lt.task.stages, held_at_start(lt), strict=True)):
        tool_obj = st.frames.tool.partition(".")[0]
        if st.frames.tool != "tcp" and tool_obj != held:
            yield ctx.finding(
                "CS101",
                f"tool frame '{st.frames.tool}' belongs to '{tool_obj}', which is not "
                f"in the hand when stage '{st.name}' starts (holding: {held or 'nothing'})",
                k,
                "frames",
                "tool",
            )
        target = st.target  # type: ignore[attr-defined]
        if target is not None:
            p = res.pose(target).translation
            dist = math.dist(p, shoulder)
            if dist > reach:
                yield ctx.finding(
                    "CS101",
                    f"target '{target}' is {dist:.3f} m from the shoulder, beyond the "
                    f"arm's stretched length {reach:.3f} m",
                    k,
                    "target",
                )


@_check
def check_profile_pairs(ctx: LintContext) -> Iterator[Finding]:
    for k, st in enumerate(ctx.lt.task.stages):
        c, g = st.execution.controller_profile, st.guards.profile
        if g not in GUARDS_FOR[c]:
            yield ctx.finding(
                "CS102",
                f"controller profile '{c}' contradicts guard profile '{g}'; "
                f"'{c}' runs under: {', '.join(GUARDS_FOR[c])}",
                k,
                "guards",
                "profile",
            )


def _compliant(profile_id: str) -> set[str]:
    from costream_compiler.profiles import controller_profiles

    return set(controller_profiles()[profile_id].compliant_axes)


@_check
def check_ownership(ctx: LintContext) -> Iterator[Finding]:
    """CS103 (compliant but unowned) and CS104 (residual on a stiff axis)."""
    for k, st in enumerate(ctx.lt.task.stages):
        own = st.composition.ownership
        compliant = _compliant(st.execution.controller_profile)
        owned = set(expand_axes([*own.motion, *own.residual, *own.force]))
        missing = [a for a in AXES if a in compliant and a not in owned]
        if missing:
            yield ctx.finding(
                "CS103",
                f"compliant axes {', '.join(missing)} of controller profile "
                f"'{st.execution.controller_profile}' are owned by no behavior",
                k,
                "composition",
                "ownership",
            )
        stiff = [a for a in expand_axes(own.residual) if a not in compliant]
        if stiff:
            yield ctx.finding(
                "CS104",
                f"residual admitted on {', '.join(stiff)}, which controller profile "
                f"'{st.execution.controller_profile}' holds stiff (compliant: "
                f"{', '.join(a for a in AXES if a in compliant) or 'none'})",
                k,
                "composition",
                "ownership",
                "residual",
            )


@_check
def check_contact_guards(ctx: LintContext) -> Iterator[Finding]:
    for k, st in enumerate(ctx.lt.task.stages):
        if st.kind not in CONTACT_KINDS:  # type: ignore[attr-defined]
            continue
        if not {"excess_force", "excess_torque"} & set(st.guards.failure):
            yield ctx.finding(
                "CS105",
                f"contact stage '{st.name}' ({st.kind}) watches no force failure "  # type: ignore[attr-defined]
                "guard (excess_force or excess_torque)",
                k,
                "guards",
                "failure",
            )
        if not st.recovery:
            yield ctx.finding(
                "CS105",
                f"contact stage '{st.name}' ({st.kind}) has no recovery rule",  # type: ignore[attr-defined]
                k,
                "recovery",
            )


@_check
def check_residual_limits(ctx: LintContext) -> Iterator[Finding]:
    """CS106: the stage's residual bound level, resolved, against ``residual_limit``."""
    from costream_compiler import profiles

    cal = profiles.load_calibration(ctx.lt.task.platform)
    lim = cal.residual_limit
    for k, st in enumerate(ctx.lt.task.stages):
        level = st.composition.residual_bounds
        if level == "none" or not st.composition.ownership.residual:
            continue
        b = cal.residual_bounds[level]
        over = []
        if b.translation_m > lim.translation_m:
            over.append(f"translation {b.translation_m:.4g} m > {lim.translation_m:.4g} m")
        if b.rotation_rad > lim.rotation_rad:
            over.append(f"rotation {b.rotation_rad:.4g} rad > {lim.rotation_rad:.4g} rad")
        if over:
            yield ctx.finding(
                "CS106",
                f"residual bounds '{level}' exceed the calibrated residual_limit of "
                f"{ctx.lt.task.platform}: {'; '.join(over)}",
                k,
                "composition",
                "residual_bounds",
            )


@_check
def check_force_targets(ctx: LintContext) -> Iterator[Finding]:
    """CS111: per force-target axis, stiffness x error clip >= target."""
    from costream_compiler.profiles import controller_profiles, load_calibration

    cal = load_calibration(ctx.lt.task.platform)
    for k, st in enumerate(ctx.lt.task.stages):
        name = st.execution.controller_profile
        prof = controller_profiles()[name]
        for axis, level in prof.force_target.items():
            rot = axis.startswith("r")
            K = cal.stiffness["rotation_nmprad" if rot else "translation_npm"][prof.stiffness[axis]]
            clip = cal.error_clip.rotation_rad if rot else cal.error_clip.translation_m
            target, unit = cal.force_target_n[level], "Nm" if rot else "N"
            if K * clip < target:
                yield ctx.finding(
                    "CS111",
                    f"controller profile '{name}' asks for {target:g} {unit} along {axis}, but "
                    f"its {axis} stiffness ({K:g}) times the error clip ({clip:g}) can exert at "
                    f"most {K * clip:.3g} {unit}",
                    k,
                    "execution",
                    "controller_profile",
                )


@_check
def check_gripper(ctx: LintContext) -> Iterator[Finding]:
    lt = ctx.lt
    for k, (st, held) in enumerate(zip(lt.task.stages, held_at_start(lt), strict=True)):
        closes = st.gripper == "close" or st.kind == "grasp"  # type: ignore[attr-defined]
        if closes and held:
            yield ctx.finding(
                "CS107", f"stage '{st.name}' grasps while already holding '{held}'", k, "gripper"
            )
        elif st.gripper == "open" and not held:
            yield ctx.finding(
                "CS107",
                f"stage '{st.name}' releases while holding nothing (release before grasp)",
                k,
                "gripper",
            )


@_check
def check_unused_objects(ctx: LintContext) -> Iterator[Finding]:
    lt = ctx.lt
    used: set[str] = set()
    for st in lt.task.stages:
        refs = [
            st.target,
            st.frames.task_frame,
            st.frames.tool,  # type: ignore[attr-defined]
            *(t.target for t in st.objective.residuals),
        ]
        used.update(r.partition(".")[0] for r in refs if r)
    for p in lt.task.scene.predicates:
        used.update(p.args)
    used.update(f.parent.partition(".")[0] for f in lt.task.scene.frames)
    if lt.task.scene.robot.held_object:
        used.add(lt.task.scene.robot.held_object)
    for i, o in enumerate(lt.task.scene.objects):
        if o.id not in used:
            yield ctx.finding(
                "CS108",
                f"object '{o.id}' is never used by a stage or predicate",
                None,
                loc=lt.scene_location("objects", i, "id"),
            )


_ALWAYS_WATCHED = {"timeout", "joint_limit"}


@_check
def check_recovery(ctx: LintContext) -> Iterator[Finding]:
    for k, st in enumerate(ctx.lt.task.stages):
        watched = set(st.guards.failure) | _ALWAYS_WATCHED
        for j, r in enumerate(st.recovery):
            if r.on not in watched:
                yield ctx.finding(
                    "CS109",
                    f"recovery rule on '{r.on}' can never fire: stage '{st.name}' "
                    f"does not watch it (guards.failure: {', '.join(st.guards.failure)})",
                    k,
                    "recovery",
                    j,
                    "on",
                )


@_check
def check_residual_bounds(ctx: LintContext) -> Iterator[Finding]:
    for k, st in enumerate(ctx.lt.task.stages):
        axes = expand_axes(st.composition.ownership.residual)
        level = st.composition.residual_bounds
        if axes and level == "none":
            yield ctx.finding(
                "CS110",
                f"residual admitted on {', '.join(axes)} but "
                "residual_bounds is 'none' (always clipped to zero)",
                k,
                "composition",
                "ownership",
                "residual",
            )
        elif not axes and level != "none":
            yield ctx.finding(
                "CS110",
                f"residual_bounds '{level}' set but no axis admits a residual",
                k,
                "composition",
                "residual_bounds",
            )


@_check
def check_tactile_observability(ctx: LintContext) -> Iterator[Finding]:
    """CS112: residual axes on a held part whose declared surface cannot be tracked."""
    from costream_compiler.tactile_observability import untrackable_reason

    lt = ctx.lt
    objects = {o.id: o for o in lt.task.scene.objects}
    held, grasp = lt.task.scene.robot.held_object, None
    for k, st in enumerate(lt.task.stages):
        if st.gripper == "close" or st.kind == "grasp":  # type: ignore[attr-defined]
            obj_id, _, part = (st.target or "").partition(".")  # type: ignore[attr-defined]
            held, grasp = (obj_id or held), (part or None)
        elif st.gripper == "open":
            held = grasp = None
        residual = expand_axes(st.composition.ownership.residual)
        obj = objects.get(held or "")
        if not residual or obj is None or not obj.grasps:
            continue
        g = next((g for g in obj.grasps if g.id == grasp), obj.grasps[0])
        surface = obj.surface.model_dump() if obj.surface is not None else None
        reason = untrackable_reason(obj.geometry.model_dump(), surface, g.pose.to_se3())
        if reason:
            yield ctx.finding(
                "CS112",
                f"tactile residual on {', '.join(residual)} cannot run on '{obj.id}' held by "
                f"'{g.id}': {reason}",
                k,
                "composition",
                "ownership",
                "residual",
            )


#: The finest relief the GelSight Mini resolves (CS113): 8 pixels of 0.0634 mm, 5 um deep.
MIN_RELIEF_PERIOD_MM = 0.5
MIN_RELIEF_AMPLITUDE_MM = 0.005


@_check
def check_surface_relief(ctx: LintContext) -> Iterator[Finding]:
    """CS113: declared relief below the sensor's resolution."""
    for i, o in enumerate(ctx.lt.task.scene.objects):
        srf = o.surface
        if srf is None or srf.relief == "smooth":
            continue
        for field_, value, least in (
            ("period_mm", srf.period_mm, MIN_RELIEF_PERIOD_MM),
            ("amplitude_mm", srf.amplitude_mm, MIN_RELIEF_AMPLITUDE_MM),
        ):
            if value is not None and value < least:
                yield ctx.finding(
                    "CS113",
                    f"object '{o.id}': {srf.relief} {field_} {value:g} is below the "
                    f"{least:g} mm the tactile sensor resolves; it will track as smooth",
                    None,
                    loc=ctx.lt.scene_location("objects", i, "surface", field_),
                )


@_check
def check_scene_feasibility(ctx: LintContext) -> Iterator[Finding]:
    """CS114: the compiler's scene-level feasibility checks, as lint findings."""
    from costream_compiler.feasibility import scene_diagnostics
    from costream_compiler.profiles import load_calibration

    lt = ctx.lt
    cal = load_calibration(lt.task.platform)
    task_dir = lt.task_path.resolve().parent
    for d in scene_diagnostics(lt.task.scene, lt.scene_location, cal, task_dir):
        msg = d.message + ("; valid choices: " + ", ".join(d.choices) if d.choices else "")
        yield ctx.finding("CS114", msg, None, loc=d.location)


# the checks of other modules register themselves with @_check on import
from costream_compiler.lint import force_rules, pose_rules, compiled  # noqa: E402,F401,I001
