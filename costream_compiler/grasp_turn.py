"""Half-turned grasps: the same hold, the wrist half a turn round, where that keeps the
arm further from its joint limits.

A parallel gripper's two fingers are alike, so a grasp frame ``G`` (the TCP pose in the
part's frame) and ``G Rz(pi)`` (the TCP turned half a turn about its own z, the fingers
swapped) put the same pads on the same faces of the part with the same force: the hold
is the same whatever the part's shape; only the wrist, and with it the rest of the arm,
differs. A task written with one of them may run the arm to within a few degrees of a
joint limit (a board taken from a tray needs the Panda's last joint at 2.87 of its 2.90
rad), where a perception error of a degree or two then stops it; the other may keep it
far away.

:func:`turn_grasps` follows the arm along the compiled task (damped least squares from
the start configuration, continued sample to sample, with the limits relaxed so that the
path shows how far past a limit it would go) and measures each joint's margin to its
hardware limit. For every grasp the task closes on (not one the robot holds at the start),
when the stages from its approach to the stage after its release come within
:data:`TURN_MARGIN_RAD` of a limit, it compiles the task again with that grasp turned,
and with a cavity the part goes into turned as well when the cavity is the same turned
half a turn (a plain slot, a round bore; not a keyed socket): a board perceived the other
way round in its tray is then taken with the wrist as usual and goes into its slot the
other way round, with the wrist as usual again. It keeps the turn that gives that stretch
the most margin, when it adds at least :data:`TURN_GAIN_RAD` and the task's smallest
margin does not shrink. The plan's scene carries the grasp and the cavity as they will be
used, and a note says what was turned and why.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from costream_compiler.schema.common import Pose
from costream_compiler.schema.scene import Scene
from costream_plan.se3 import SE3

#: a grasp whose segment comes this close to a joint limit is tried turned, rad
TURN_MARGIN_RAD = 0.35
#: the turn is kept when it adds at least this much margin to the segment, rad
TURN_GAIN_RAD = 0.1
#: TCP poses per stage at which the arm's configuration is followed
MARGIN_SAMPLES = 12
#: how far past its limits the followed configuration may go (so a path that would cross
#: a limit shows a negative margin instead of stopping at it), rad
FOLLOW_SLACK_RAD = np.pi

_HALF_TURN_Z = SE3(np.diag([-1.0, -1.0, 1.0]), np.zeros(3))


def joint_margins(packets: list[dict[str, Any]], cal: Any, q_start: Any) -> list[float]:
    """Per stage, the smallest margin of any joint to its hardware limit (rad; negative:
    past it) along the arm's configuration followed from ``q_start`` through the stages."""
    from costream_compiler.feasibility import stage_tcp_targets
    from costream_compiler.reachability import WARM_ITERATIONS, Arm, _iterate

    hw = cal.hardware
    lo = np.asarray(hw.joint_position_min_rad, float)
    hi = np.asarray(hw.joint_position_max_rad, float)
    arm = dataclasses.replace(
        Arm.from_calibration(cal), q_min=lo - FOLLOW_SLACK_RAD, q_max=hi + FOLLOW_SLACK_RAD
    )
    q = np.asarray(q_start, float)
    out = []
    T_end: SE3 | None = None
    for packet in packets:
        worst = np.inf
        targets = [T for _, T in stage_tcp_targets(packet, MARGIN_SAMPLES)]
        if T_end is not None and packet["grounding"]["source"] == "current_pose":
            # anchored where the TCP is when the stage starts, as the runtime does
            shift = T_end @ SE3.from_dict(packet["anchor"]).inverse()
            targets = [shift @ T for T in targets]
        for T_W_tcp in targets:
            q = _iterate(arm, T_W_tcp, q[None, :], WARM_ITERATIONS).q
            worst = min(worst, float(np.minimum(q - lo, hi - q).min()))
        T_end = targets[-1]
        out.append(worst)
    return out


def _grasp_ref(packet: dict[str, Any]) -> str | None:
    """``<object>.<grasp>`` the stage holds (or closes on) the part by; None: nothing."""
    h = packet.get("held_object")
    return f"{h['id']}.{h['grasp']}" if h else None


def _closing_grasps(packets: list[dict[str, Any]], held_at_start: str | None) -> list[str]:
    refs: list[str] = []
    for p in packets:
        ref = _grasp_ref(p)
        closing = p.get("gripper", {}).get("command") == "close"
        if closing and ref and p["held_object"]["id"] != held_at_start and ref not in refs:
            refs.append(ref)
    return refs


def _turn_pose(pose: Pose) -> Pose:
    T = pose.to_se3() @ _HALF_TURN_Z
    return Pose(pos=T.translation.tolist(), quat_wxyz=T.quat_wxyz.tolist())


def turned(scene: Scene, ref: str) -> Scene:
    """``scene`` with the grasp or affordance ``<object>.<part>`` turned half a turn about
    its own z."""
    obj_id, _, pid = ref.partition(".")
    objects = []
    for o in scene.objects:
        if o.id == obj_id:
            o = o.model_copy(
                update={
                    "grasps": [
                        g.model_copy(update={"pose": _turn_pose(g.pose)}) if g.id == pid else g
                        for g in o.grasps
                    ],
                    "affordances": [
                        a.model_copy(update={"pose": _turn_pose(a.pose)}) if a.id == pid else a
                        for a in o.affordances
                    ],
                }
            )
        objects.append(o)
    return scene.model_copy(update={"objects": objects})


def _half_turn_symmetric(scene: Scene, ref: str) -> bool:
    """Is the affordance ``ref`` the same cavity turned half a turn about its axis (a round
    bore, a plain rectangular or square slot or socket; not a keyed one)?"""
    from costream_plan.symmetry import yaw_symmetry_deg

    obj_id, _, pid = ref.partition(".")
    obj = next((o for o in scene.objects if o.id == obj_id), None)
    aff = next((a for a in (obj.affordances if obj else ()) if a.id == pid), None)
    if aff is None or aff.type not in ("bore", "slot", "socket"):
        return False
    sym = yaw_symmetry_deg(aff.model_dump())
    return sym is None or sym == 0 or 180.0 % sym < 1e-6


def _candidates(
    scene: Scene, ref: str, packets: list[dict[str, Any]], a: int, b: int
) -> list[tuple[tuple[str, ...], Scene]]:
    """The ways to take ``ref``'s stretch turned: the grasp; the grasp and a half-turn
    symmetric cavity the part goes into (so the wrist need not turn there either); the
    cavity alone."""
    targets = sorted(
        {p["target"] for p in packets[a : b + 1] if p.get("target") and p["target"] != ref}
    )
    out = [((ref,), turned(scene, ref))]
    for t in targets:
        if _half_turn_symmetric(scene, t):
            out.append(((ref, t), turned(turned(scene, ref), t)))
            out.append(((t,), turned(scene, t)))
    return out


def turn_grasps(
    scene: Scene,
    compile_stages: Callable[[Scene], list[dict[str, Any]]],
    cal: Any,
    notes: list[str],
) -> tuple[Scene, list[dict[str, Any]]]:
    """The scene with its grasps (and the symmetric cavities their parts go into) turned
    where that keeps the arm off its joint limits, and the stages compiled with it (see
    the module's docstring). A turn that does not compile is not taken."""
    from costream_compiler.errors import CostreamError

    packets = compile_stages(scene)
    q0 = scene.robot.q
    refs_closed = _closing_grasps(packets, scene.robot.held_object)
    margins = joint_margins(packets, cal, q0) if refs_closed else []
    for ref in refs_closed:
        a, b = _stretch(packets, ref)
        base = min(margins[a : b + 1])
        if base >= TURN_MARGIN_RAD:
            continue
        best = None
        for refs, other in _candidates(scene, ref, packets, a, b):
            try:
                other_packets = compile_stages(other)
            except CostreamError:
                continue
            m2 = joint_margins(other_packets, cal, q0)
            seg = min(m2[a : b + 1])
            better = best is None or seg > best[0]
            if better and seg - base >= TURN_GAIN_RAD and min(m2) >= min(margins) - 1e-9:
                best = (seg, refs, other, other_packets, m2)
        if best is not None:
            seg, refs, scene, packets, margins = best
            why = [
                "the fingers swapped" if r == ref else f"'{r}' is the same cavity turned"
                for r in refs
            ]
            notes.append(
                f"{' and '.join(repr(r) for r in refs)} turned half a turn about "
                f"{'its' if len(refs) == 1 else 'their'} z ({'; '.join(why)}): the arm keeps "
                f"{seg:.2f} rad from its joint limits from '{packets[a]['name']}' to "
                f"'{packets[b]['name']}', not {base:.2f} rad"
            )
    return scene, packets


def _stretch(packets: list[dict[str, Any]], ref: str) -> tuple[int, int]:
    """(first, last) stage index of ``ref``'s stretch: from the first stage aimed at the
    grasp frame (its approach) to the stage after the last that holds the part by it."""
    first = next((k for k, p in enumerate(packets) if p.get("target") == ref), None)
    holding = [k for k, p in enumerate(packets) if _grasp_ref(p) == ref]
    a = min([k for k in (first, *holding) if k is not None])
    b = min(max(holding) + 1, len(packets) - 1)
    return a, b
