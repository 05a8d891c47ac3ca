"""CS119: a tool frame whose z points against the progress direction.

A stage that moves a held part's tool frame (``frames.tool: <object>.<part>``) onto a
target lines the tool frame's z up with the target's z (into the bore, onto the button).
Held by its grasp, the part then puts the hand where the grasp says: the TCP at the target
frame times ``T_tool_tcp``. When that TCP's z points up (more than 60 deg above the
horizontal), the arm would have to hold the hand upside down to do it — the compiler then
refuses the stage as unreachable (CS116) without saying why. Almost always the tool frame's
z points into the part instead of out of its leading end. The description is in
:data:`~costream_compiler.lint.rules.RULES`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from costream_compiler.lint.rules import Finding, LintContext, _check

#: TCP z's world-z component above which the hand points up (sin 60 deg)
UP_LIMIT = float(np.sin(np.radians(60.0)))
#: stages that put the tool frame on the target
ALIGNING_KINDS = ("approach", "insert", "press", "place")


def _grasps_held(ctx: LintContext) -> list[tuple[str | None, str | None]]:
    """(object, grasp id) in the hand when each stage starts."""
    lt = ctx.lt
    held = lt.task.scene.robot.held_object
    grasp: str | None = None
    out = []
    for st in lt.task.stages:
        out.append((held, grasp))
        if st.gripper == "close" or st.kind == "grasp":  # type: ignore[attr-defined]
            obj_id, _, part = (st.target or "").partition(".")  # type: ignore[attr-defined]
            held, grasp = (obj_id or held), (part or None)
        elif st.gripper == "open":
            held = grasp = None
    return out


@_check
def check_tool_against_progress(ctx: LintContext) -> Iterator[Finding]:
    """CS119: the hand would point up with the tool frame on the target."""
    from costream_compiler.frames import FrameResolver

    lt = ctx.lt
    res = FrameResolver(lt.task.scene)
    for k, (st, (held, grasp_id)) in enumerate(zip(lt.task.stages, _grasps_held(ctx), strict=True)):
        tool, target = st.frames.tool, st.target  # type: ignore[attr-defined]
        if st.kind not in ALIGNING_KINDS or tool == "tcp" or not target:  # type: ignore[attr-defined]
            continue
        obj = res.objects.get(tool.partition(".")[0])
        if obj is None or obj.id != held or not obj.grasps:
            continue
        g = next((g for g in obj.grasps if g.id == grasp_id), obj.grasps[0])
        T_tool_tcp = res.part_in_object(tool).inverse() @ g.pose.to_se3()
        tcp_z = res.pose(target).rotation @ T_tool_tcp.rotation[:, 2]
        if float(tcp_z[2]) > UP_LIMIT:
            tz = res.pose(target).rotation[:, 2]
            yield ctx.finding(
                "CS119",
                f"stage '{st.name}': with tool frame '{tool}' on '{target}' (its z along "
                "the target's z, "
                f"[{tz[0]:.2f}, {tz[1]:.2f}, {tz[2]:.2f}] in the world), the hand holding "
                f"'{obj.id}' by '{g.id}' would point up (TCP z "
                f"[{tcp_z[0]:.2f}, {tcp_z[1]:.2f}, {tcp_z[2]:.2f}]): the tool frame's z must "
                "point along the progress, out of the part's leading end",
                k,
                "frames",
                "tool",
            )
