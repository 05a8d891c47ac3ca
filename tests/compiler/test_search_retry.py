"""``search_retry``: the compiler resolves the lateral search from the stage's geometry.

Its axis lies across the fingers' closing axis (what the grasp leaves unknown), its step
is the cavity's capture range (chamfer plus the play the part leaves along the axis), and
its attempts come from the calibration. A stage whose task frame is not a cavity, or that
holds nothing, is refused with a located message and the valid actions.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from costream_compiler.compiler import compile_task
from costream_compiler.profiles import load_calibration
from tests.compiler.test_cli_bad_input import compile_expect_error, edit, has_location
from tests.conftest import EXAMPLES


def test_the_gpu_insertion_searches_along_the_slot_by_its_capture_range() -> None:
    plan = compile_task(EXAMPLES / "gpu_insertion" / "task.yaml")
    st = next(s for s in plan.stages if s.name == "insert")
    (rule,) = [r for r in st.recovery if r.action == "search_retry"]
    # The slot's length runs along its frame's y; the card's 12 mm thickness lies along
    # the slot's width, where the fingers centre it, so the search runs along the length.
    ax, ay, az = rule.search.axis_I
    assert abs(ay) == pytest.approx(1.0) and abs(ax) < 1e-9 and az == 0.0
    # 1.5 mm chamfer + (102 mm slot - 100 mm card) / 2
    assert rule.search.step_m == pytest.approx(0.0015 + 0.001, abs=1e-9)
    assert rule.max_retries == load_calibration("franka_panda").search_points
    assert rule.back_off_m == load_calibration("franka_panda").back_off_m


@pytest.fixture
def gpu_dir(tmp_path: Path) -> Path:
    d = tmp_path / "gpu"
    shutil.copytree(EXAMPLES / "gpu_insertion", d)
    return d


def test_a_search_without_a_cavity_or_a_held_part_is_refused(gpu_dir: Path) -> None:
    task = gpu_dir / "task.yaml"
    # the grasp stage: its target is a grasp frame, not a cavity, and the hand is empty
    old = "{on: excess_force, action: back_off_retry}, {on: timeout, action: safe_stop}"
    edit(task, old, old.replace("back_off_retry", "search_retry"))
    text = compile_expect_error(task, "search_retry", "holds nothing", "back_off_retry")
    assert has_location(text, "task.yaml")


def test_a_search_into_a_cavity_without_capture_range_is_refused(gpu_dir: Path) -> None:
    task = gpu_dir / "task.yaml"
    # no chamfer and a slot exactly the card's length: nothing to step by
    edit(task, "width: 0.0135, length: 0.102, depth: 0.008, chamfer: 0.0015",
         "width: 0.0135, length: 0.1, depth: 0.008")  # fmt: skip
    compile_expect_error(task, "search_retry has no capture range", "0.00 mm of play")
