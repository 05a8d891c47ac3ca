"""Joint-space feasibility at compile time (costream_compiler/joint_path.py): a stage the arm
can reach pose by pose but not follow at its timing is turned about a free axis, slowed, or
refused with a located message — never compiled into a plan the arm cannot run."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import numpy as np
import pytest

from costream_compiler.compiler import compile_loaded
from costream_compiler.errors import InputError
from costream_compiler.joint_path import follow_task, make_followable
from costream_compiler.loader import load_task
from costream_compiler.profiles import load_calibration

REPO = Path(__file__).resolve().parents[2]

#: the drill bit goes into a horizontal bore in the robot-facing side of a tall block: the
#: approach turns the bit from pointing down to pointing forward, and the turn about the
#: bore's axis nearest the tool's (the grounding's warm start) runs the wrist (joint 5) past
#: its limit at 1.5x its speed limit (the runtime stopped it on joint_velocity, 3.3 s in)
HORIZONTAL_TASK = """\
instruction: Insert the drill bit into the horizontal hole in the side of the block.
platform: franka_panda
scene: scene.yaml
template:
  name: peg_insertion
  params:
    object: drill_bit
    grasp: drill_bit.shank
    tool: drill_bit.tip
    target: fixture.bore
    depth_m: 0.02
"""


@pytest.fixture
def horizontal_bore(tmp_path: Path) -> Path:
    scene = (REPO / "examples/drill_insertion/scene.yaml").read_text()
    scene = scene.replace(
        "pose: {pos: [0.5, 0.15, 0.025], quat_wxyz: [1, 0, 0, 0]}\n"
        "    geometry: {type: box, size: [0.1, 0.1, 0.05]}",
        "pose: {pos: [0.6, 0.15, 0.1], quat_wxyz: [1, 0, 0, 0]}\n"
        "    geometry: {type: box, size: [0.1, 0.1, 0.2]}",
    ).replace(
        "- {id: bore, type: bore, pose: {pos: [0, 0, 0.025], quat_wxyz: [0, 1, 0, 0]},",
        "- {id: bore, type: bore, pose: {pos: [-0.05, 0, 0.03], "
        "quat_wxyz: [0.70710678, 0, 0.70710678, 0]},",
    )
    assert "0.70710678" in scene and "[0.1, 0.1, 0.2]" in scene
    d = tmp_path / "horizontal"
    d.mkdir()
    (d / "scene.yaml").write_text(scene)
    (d / "task.yaml").write_text(HORIZONTAL_TASK)
    return d / "task.yaml"


def _paths(plan):  # type: ignore[no-untyped-def]
    stages = [s.model_dump(mode="json") for s in plan.stages]
    cal = load_calibration(plan.platform.id)
    return stages, cal, follow_task(stages, cal, np.asarray(plan.scene.robot.q, float))


def test_horizontal_bore_gets_a_turn_the_arm_can_follow(horizontal_bore: Path) -> None:
    notes: list[str] = []
    plan = compile_loaded(load_task(horizontal_bore), notes)
    assert any("'approach' turned" in n and "free axis" in n for n in notes), notes
    _, cal, paths = _paths(plan)
    for st, r in zip(plan.stages, paths, strict=True):
        assert r.peak_ratio <= cal.safety_margin, (st.name, r)
        assert r.min_limit_margin_rad >= cal.joint_limit_margin_rad, (st.name, r)


def test_examples_are_left_as_they_compile(tmp_path: Path) -> None:
    """The check changes nothing where every stage is followable: no note, and the arm
    keeps its margins along the drill example."""
    d = tmp_path / "drill"
    shutil.copytree(REPO / "examples/drill_insertion", d)
    notes: list[str] = []
    plan = compile_loaded(load_task(d / "task.yaml"), notes)
    assert not any("joint_path" in n for n in notes)
    _, _, paths = _paths(plan)
    assert max(r.peak_ratio for r in paths) < 0.5
    assert min(r.min_limit_margin_rad for r in paths) > 0.3


def test_a_path_no_turn_or_timing_can_fix_is_refused_where_it_is_written(
    horizontal_bore: Path,
) -> None:
    """The stages as the grounding first turned them (the bit's turn nearest the tool's),
    with the free axis taken away: the wrist would pass its limit, which no slower timing
    changes, so the task is refused on the approach stage's target, naming the joint."""
    lt = load_task(horizontal_bore)
    from costream_compiler.compiler import _compile_stages

    cal = load_calibration("franka_panda")
    packets = _compile_stages(lt, cal)  # before the joint-space check
    fixed = copy.deepcopy(packets)
    for p in fixed:  # no free turn left to try
        p["grounding"]["problem"] = [
            t for t in p["grounding"]["problem"] if t.get("type") != "orientation_align"
        ]
    q0 = np.asarray(lt.task.scene.robot.q, float)
    assert not all(
        r.min_limit_margin_rad >= cal.joint_limit_margin_rad for r in follow_task(fixed, cal, q0)
    )
    with pytest.raises(InputError) as e:
        make_followable(
            fixed, lambda _adjust: copy.deepcopy(fixed), cal, q0, [], lt.stage_location,
            [p["name"] for p in fixed],
        )  # fmt: skip
    d = e.value.diagnostics[0]
    assert d.code == "joint-path"
    assert "stage 'approach'" in d.message and "joint 5" in d.message
    assert "past its limit" in d.message
    assert d.location is not None and Path(d.location.file).name == "task.yaml"
    assert d.location.line is not None


@pytest.mark.slow
def test_horizontal_bore_runs_in_the_world(horizontal_bore: Path) -> None:
    """The turned plan runs: every stage done, the bit judged in the bore in the world."""
    from costream_runtime.run import RunOptions, run_plan_sim

    plan = compile_loaded(load_task(horizontal_bore))
    s = run_plan_sim(plan, RunOptions(seed=3, verbose=False), echo=lambda _m: None)
    assert s["stages_done"] == s["stages_total"], s["failure_reason"]
    assert s["world"]["ok"], s["world"]["reasons"]


def test_another_arm_configuration_is_chosen_where_no_turn_suffices(tmp_path: Path) -> None:
    """A drawn horizontal socket (family seed 1, variant 7: a square box into the side of a
    block): no turn of the approach alone keeps the arm within its limits; the redundancy
    pulled toward another configuration at the approach's goal does, and the plan carries
    that posture in its controller packets from the approach on."""
    import subprocess
    import sys

    out = tmp_path / "fam"
    subprocess.run(
        [sys.executable, "-m", "costream_compiler", "family", "generate",
         str(REPO / "families/insertion.yaml"), "--seed", "1", "--tasks", "8", "-o", str(out)],
        check=True, capture_output=True,
    )  # fmt: skip
    notes: list[str] = []
    plan = compile_loaded(load_task(out / "insertion_0007/task.yaml"), notes)
    assert any("redundancy pulled" in n for n in notes), notes
    stages, cal, paths = _paths(plan)
    k = next(i for i, s in enumerate(stages) if s["name"] == "approach")
    assert stages[k]["controller"]["nullspace_posture_q"] != list(cal.home_q)
    for st, r in zip(stages, paths, strict=True):
        assert r.peak_ratio <= cal.safety_margin, (st["name"], r)
        assert r.min_limit_margin_rad >= cal.joint_limit_margin_rad, (st["name"], r)


def test_a_stage_only_too_fast_is_timed_slower(tmp_path: Path) -> None:
    """The drill example's first stage as if timed 5x faster (its samples' times divided
    by 5: joint 2 at ~1.25x its speed limit, within its range): the check asks the compiler
    for that stage slower by what the speed needs, and the compiled stage then keeps to
    the calibration's share of the joint speeds."""
    from costream_compiler.compiler import _compile_stages

    d = tmp_path / "drill"
    shutil.copytree(REPO / "examples/drill_insertion", d)
    lt = load_task(d / "task.yaml")
    cal = load_calibration("franka_panda")
    packets = _compile_stages(lt, cal)
    fast = copy.deepcopy(packets)
    fast[0]["motion"]["t"] = [t / 5.0 for t in fast[0]["motion"]["t"]]
    q0 = np.asarray(lt.task.scene.robot.q, float)
    r0 = follow_task(fast, cal, q0)[0]
    assert r0.peak_ratio > cal.safety_margin and r0.min_limit_margin_rad > 0.1
    notes: list[str] = []
    out = make_followable(
        fast, lambda adjust: _compile_stages(lt, cal, adjust), cal, q0, notes,
        lt.stage_location, [p["name"] for p in fast],
    )  # fmt: skip
    assert any("'pre_grasp' timed" in n and "slower" in n for n in notes), notes
    assert out[0]["motion"]["duration_s"] > packets[0]["motion"]["duration_s"]
    assert follow_task(out, cal, q0)[0].peak_ratio <= cal.safety_margin
