"""``compile_task``: task file -> frozen plan (pure and deterministic).

Same inputs (task, scene, templates, profiles, calibration, compiler version) give the
same plan, byte for byte: no timestamps, no absolute paths, no timings in the plan.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from costream_compiler import __version__
from costream_compiler.frames import FrameResolver
from costream_compiler.loader import LoadedTask, load_task
from costream_compiler.profiles import (
    calibration_sha256,
    controller_profiles,
    file_sha256,
    guard_profiles,
    load_calibration,
    profile_source_files,
)
from costream_compiler.stage_compiler import HeldObject, StageContext, compile_stage
from costream_plan.io import seal
from costream_plan.model import PLAN_SCHEMA_VERSION, Plan


def _mesh(lt: LoadedTask, i: int, rel: str) -> dict[str, Any]:
    from costream_compiler.errors import Diagnostic, InputError
    from costream_compiler.mesh_inline import mesh_record

    try:
        return mesh_record(lt.task_path.resolve().parent / rel)
    except (OSError, ValueError) as e:
        raise InputError(
            Diagnostic(
                f"mesh file '{rel}': {e}",
                lt.scene_location("objects", i, "geometry", "path"),
                code="not-mesh",
            )
        ) from None


def _scene_json(lt: LoadedTask) -> dict[str, Any]:
    """The Scene Summary with every pose normalised to ``{pos, quat_wxyz}``."""
    scene = lt.task.scene
    res = FrameResolver(scene)

    def pose(p):  # type: ignore[no-untyped-def]
        return p.to_se3().as_dict()

    objects = []
    for i, o in enumerate(scene.objects):
        d = o.model_dump(by_alias=True, exclude_none=True)
        d["pose"] = pose(o.pose)
        if o.geometry.type == "mesh":  # the plan carries the mesh, not a path
            d["geometry"] |= _mesh(lt, i, o.geometry.path)
        d["grasps"] = [{**g.model_dump(exclude_none=True), "pose": pose(g.pose)} for g in o.grasps]
        d["affordances"] = [
            {**a.model_dump(exclude_none=True), "pose": pose(a.pose)} for a in o.affordances
        ]
        objects.append(d)
    return {
        "objects": objects,
        "frames": [{"id": f.id, "T_W_frame": res.pose(f.id).as_dict()} for f in scene.frames],
        "predicates": [p.model_dump() for p in scene.predicates],
        "robot": scene.robot.model_dump(),
    }


def _with_scene(lt: LoadedTask, scene: Any) -> LoadedTask:
    """``lt`` with its task's scene replaced (``lt`` itself when it is the same scene)."""
    if scene is lt.task.scene:
        return lt
    return dataclasses.replace(lt, task=lt.task.model_copy(update={"scene": scene}))


def compile_loaded(lt: LoadedTask, notes: list[str] | None = None) -> Plan:
    """Compile a loaded task; ``notes`` (when given) receives what the compiler changed in
    the scene as written (a part located by its seat, a grasp turned half a turn)."""
    from costream_compiler.grasp_turn import turn_grasps
    from costream_compiler.seating import rest_on_table, seat_parts

    notes = [] if notes is None else notes
    # a part resting in a better-known seat is located by it (axis and floor), a part
    # resting on the table by the table (height and tilt)
    scene, seat_notes = seat_parts(lt.task.scene)
    notes += seat_notes
    scene, rest_notes = rest_on_table(scene)
    notes += rest_notes
    lt = _with_scene(lt, scene)
    cal = load_calibration(lt.task.platform)
    from costream_compiler.errors import InputError
    from costream_compiler.feasibility import scene_diagnostics

    task_dir = lt.task_path.resolve().parent
    diags = scene_diagnostics(lt.task.scene, lt.scene_location, cal, task_dir)
    if diags:  # before grounding and sampling: an impossible scene is refused at once
        raise InputError(diags)

    def compile_with(scene: Any) -> list[dict[str, Any]]:
        return _compile_stages(_with_scene(lt, scene), cal)

    # a grasp the fingers can take either way round is taken the way that keeps the arm
    # off its joint limits
    scene, stages = turn_grasps(lt.task.scene, compile_with, cal, notes)
    lt = _with_scene(lt, scene)
    # every stage's path followable in joint space at its timing (a free turn chosen, a
    # stage slowed, or the task refused; joint_path.py)
    from costream_compiler.joint_path import make_followable

    stages = make_followable(
        stages,
        lambda adjust: _compile_stages(lt, cal, adjust),
        cal,
        np.asarray(lt.task.scene.robot.q, float),
        notes,
        lt.stage_location,
        [s["name"] for s in stages],
    )
    task = lt.task
    sources = dict(sorted(lt.sources.items()))
    for name, path in profile_source_files(task.platform).items():
        sources[name] = file_sha256(path)
    plan = {
        "schema_version": PLAN_SCHEMA_VERSION,
        "compiler_version": __version__,
        "platform": {
            "id": task.platform,
            "calibration_sha256": calibration_sha256(task.platform),
            "control_rate_hz": float(cal.hardware.control_rate_hz),
            "gripper": dict(cal.gripper),
        },
        "instruction": task.instruction,
        "sources": sources,
        "scene": _scene_json(lt),
        "stages": stages,
    }
    return seal(plan)


def _compile_stages(
    lt: LoadedTask, cal: Any, adjust: dict[int, Any] | None = None
) -> list[dict[str, Any]]:
    """The stage packets of ``lt`` (its scene checked already); raises InputError."""
    from costream_compiler.kinematics import calibrated_tcp_pose

    task = lt.task
    ctrl_lib, guard_lib = controller_profiles(), guard_profiles()
    res = FrameResolver(task.scene)
    robot = task.scene.robot
    held = None
    if robot.held_object:
        obj = res.objects[robot.held_object]
        if not obj.grasps:
            from costream_compiler.errors import Diagnostic, InputError

            raise InputError(
                Diagnostic(
                    f"held object '{obj.id}' has no grasp frame to say how it is held",
                    lt.scene_location("robot", "held_object"),
                    code="schema",
                )
            )
        g = obj.grasps[0]
        held = HeldObject(obj.id, g.id, g.pose.to_se3())
    task_dir = lt.task_path.resolve().parent
    from costream_compiler.errors import InputError
    from costream_compiler.feasibility import stage_diagnostics

    ctx = StageContext(calibrated_tcp_pose(np.array(robot.q), cal), held, None, None)
    stages = []
    for k, st in enumerate(task.stages):

        def locate(*path, _k=k):  # type: ignore[no-untyped-def]
            return lt.stage_location(_k, *path)

        packet, ctx = compile_stage(
            k,
            st,
            ctx,
            res,
            cal,
            ctrl_lib[st.execution.controller_profile],
            guard_lib[st.guards.profile],
            locate,
            task_dir,
            (adjust or {}).get(k),
        )
        stages.append(packet)
    diags = stage_diagnostics(task.stages, stages, res, cal, robot.q, lt.stage_location)
    if diags:
        raise InputError(diags)
    return stages


def compile_task(path: Path) -> Plan:
    """Load, validate, ground, resolve and freeze ``path``. Raises InputError on bad input."""
    return compile_loaded(load_task(Path(path)))
