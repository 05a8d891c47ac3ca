"""Force rules: a force target nothing owns (CS117), a limit below the force the stage
before applies (CS118). Their descriptions are in :data:`~costream_compiler.lint.rules.RULES`.
"""

from __future__ import annotations

from collections.abc import Iterator

from costream_compiler.lint.rules import Finding, LintContext, _check
from costream_compiler.schema.common import expand_axes

#: CS118: a following stage's limit must clear the applied force by this factor.
LIMIT_MARGIN = 1.25


def applied_force(ctx: LintContext, k: int) -> dict[str, float]:
    """The force (N, translation axes) or torque (Nm, rotation axes) stage ``k`` pushes
    with: its controller's force targets on the axes its composition owns as force."""
    from costream_compiler.profiles import controller_profiles, load_calibration

    st = ctx.lt.task.stages[k]
    cal = load_calibration(ctx.lt.task.platform)
    prof = controller_profiles()[st.execution.controller_profile]
    owned = set(expand_axes(st.composition.ownership.force))
    return {a: float(cal.force_target_n[lvl]) for a, lvl in prof.force_target.items() if a in owned}


@_check
def check_unowned_force_target(ctx: LintContext) -> Iterator[Finding]:
    """CS117: a force target on an axis ``ownership.force`` does not admit."""
    from costream_compiler.profiles import controller_profiles

    for k, st in enumerate(ctx.lt.task.stages):
        name = st.execution.controller_profile
        targets = controller_profiles()[name].force_target
        owned = set(expand_axes(st.composition.ownership.force))
        missing = [a for a in targets if a not in owned]
        if missing:
            yield ctx.finding(
                "CS117",
                f"controller profile '{name}' has a force target on {', '.join(missing)}, but "
                f"stage '{st.name}' owns no force on it (ownership.force: "
                f"{', '.join(st.composition.ownership.force) or 'none'}); the target is never "
                "pushed. Add it: `force: [progress]`",
                k,
                "composition",
                "ownership",
            )


@_check
def check_limit_after_force(ctx: LintContext) -> Iterator[Finding]:
    """CS118: stage k+1's force/torque limit against the force stage k applies."""
    from costream_compiler.profiles import guard_profiles, load_calibration

    lt = ctx.lt
    cal = load_calibration(lt.task.platform)
    stages = lt.task.stages
    for k in range(len(stages) - 1):
        applied = applied_force(ctx, k)
        nxt = stages[k + 1]
        if not applied:
            continue
        guard = guard_profiles()[nxt.guards.profile]
        for axis, force in applied.items():
            rot = axis.startswith("r")
            if ("excess_torque" if rot else "excess_force") not in nxt.guards.failure:
                continue
            limits = cal.torque_limit_nm if rot else cal.force_limit_n
            limit = limits[guard.torque_limit if rot else guard.force_limit]
            unit = "Nm" if rot else "N"
            if limit < LIMIT_MARGIN * force:
                yield ctx.finding(
                    "CS118",
                    f"stage '{nxt.name}' starts where '{stages[k].name}' pushed with "
                    f"{force:g} {unit} along {axis}, but its guard profile '{nxt.guards.profile}' "
                    f"trips at {limit:g} {unit} (under {LIMIT_MARGIN:g} x {force:g}): leaving the "
                    "contact can trip it",
                    k + 1,
                    "guards",
                    "profile",
                )
