"""Half-turned grasps: a part perceived the other way round in its holder is taken with
the fingers swapped and goes into its (symmetric) slot the other way round, so the wrist
stays off its limit; a task that is far from its limits is compiled as written; a keyed
socket is never turned; and the compiler's reach check follows the TCP the runtime
commands (anchor times motion sample)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from costream_compiler.compiler import compile_loaded, compile_task
from costream_compiler.feasibility import pad_chord, stage_tcp_targets
from costream_compiler.grasp_turn import _half_turn_symmetric, joint_margins, turned
from costream_compiler.loader import load_task
from costream_compiler.profiles import load_calibration
from costream_plan.se3 import SE3
from tests.compiler.test_cli_bad_input import edit
from tests.conftest import EXAMPLES


def _pose(obj, part: str) -> SE3:  # type: ignore[no-untyped-def]
    return next(p for p in [*obj.grasps, *obj.affordances] if p.id == part).pose.to_se3()


def test_a_board_the_other_way_round_in_its_tray_is_taken_turned(tmp_path: Path) -> None:
    d = tmp_path / "ram"
    shutil.copytree(EXAMPLES / "ram_insertion", d)
    # the board stands in its tray's slot half a turn round (the slot cannot tell)
    edit(d / "scene.yaml", "pos: [0.45, -0.2, 0.0375], quat_wxyz: [1, 0, 0, 0]",
         "pos: [0.45, -0.2, 0.0375], quat_wxyz: [0, 0, 0, 1]")  # fmt: skip
    written = load_task(d / "task.yaml").task.scene
    notes: list[str] = []
    plan = compile_loaded(load_task(d / "task.yaml"), notes)
    assert any("'ram.top_edge' and 'motherboard.dimm_slot' turned" in n for n in notes), notes
    ram = next(o for o in plan.scene.objects if o.id == "ram")
    board = next(o for o in plan.scene.objects if o.id == "motherboard")
    half = SE3(np.diag([-1.0, -1.0, 1.0]), np.zeros(3))
    w_ram = next(o for o in written.objects if o.id == "ram")
    w_board = next(o for o in written.objects if o.id == "motherboard")
    assert _pose(ram, "top_edge").allclose(_pose(w_ram, "top_edge") @ half, atol=1e-9)
    assert _pose(board, "dimm_slot").allclose(_pose(w_board, "dimm_slot") @ half, atol=1e-9)
    # the same hold: the pads close across the same width of the board
    g0, g1 = _pose(w_ram, "top_edge"), _pose(ram, "top_edge")
    assert pad_chord(w_ram.geometry, g0) == pytest.approx(pad_chord(w_ram.geometry, g1))
    cal = load_calibration("franka_panda")
    packets = [s.model_dump(mode="json") for s in plan.stages]
    assert min(joint_margins(packets, cal, plan.scene.robot.q)) > 0.35


def test_a_task_far_from_its_limits_is_compiled_as_written() -> None:
    lt = load_task(EXAMPLES / "ram_insertion" / "task.yaml")
    notes: list[str] = []
    plan = compile_loaded(lt, notes)
    assert not any("turned" in n for n in notes)
    ram = next(o for o in plan.scene.objects if o.id == "ram")
    w_ram = next(o for o in lt.task.scene.objects if o.id == "ram")
    assert _pose(ram, "top_edge").allclose(_pose(w_ram, "top_edge"), atol=1e-12)


def test_keyed_sockets_are_not_half_turn_symmetric() -> None:
    scene = load_task(EXAMPLES / "cpu_placement" / "task.yaml").task.scene
    assert not _half_turn_symmetric(scene, "motherboard.cpu_socket")  # keyed on one side
    ram_scene = load_task(EXAMPLES / "ram_insertion" / "task.yaml").task.scene
    assert _half_turn_symmetric(ram_scene, "motherboard.dimm_slot")
    assert not _half_turn_symmetric(ram_scene, "ram.top_edge")  # a grasp, not a cavity
    # turning twice is the pose as written
    twice = turned(turned(ram_scene, "ram.top_edge"), "ram.top_edge")
    ram2 = next(o for o in twice.objects if o.id == "ram")
    ram0 = next(o for o in ram_scene.objects if o.id == "ram")
    assert _pose(ram2, "top_edge").allclose(_pose(ram0, "top_edge"), atol=1e-12)


def test_reach_samples_are_the_tcp_the_runtime_commands() -> None:
    plan = compile_task(EXAMPLES / "gpu_insertion" / "task.yaml")
    for st in plan.stages:
        p = st.model_dump(mode="json")
        last = stage_tcp_targets(p, 2)[-1][1]
        goal = st.goal_tcp_W.to_se3()
        dp, da = last.distance(goal)
        # the motion ends at the stage's TCP goal (an insertion overtravels 2 mm past it)
        assert dp <= 0.0021 and da < 1e-6, st.name
