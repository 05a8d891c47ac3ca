"""Keyed sockets and latching slots in the Scene Summary: schema errors located in the
scene file, the socket's keys in the yaw symmetry the solver, the judge and the world draw
share, and several cavities cut in one box."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from costream_compiler.evaluation.world_draw import seat_yaw
from costream_plan.symmetry import yaw_symmetry_deg
from tests.compiler.test_cli_bad_input import compile_expect_error, edit
from tests.conftest import EXAMPLES


def _copy(tmp_path: Path, name: str) -> Path:
    dst = tmp_path / name
    shutil.copytree(EXAMPLES / name, dst)
    return dst


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        (  # keys on a slot
            "        width: 0.003, length: 0.0045, depth: 0.002}\n      - {id: notch_nx",
            "        width: 0.003, length: 0.0045, depth: 0.002,\n"
            "         keys: [{side: '+x', width: 0.001, protrusion: 0.001}]}\n"
            "      - {id: notch_nx",
            ["keys describe a socket's orientation keys"],
        ),
        (  # a tab that runs past its wall's end
            '{side: "+x", offset: -0.012, width: 0.002, protrusion: 0.0015}\n'
            '          - {side: "-x", offset: -0.012, width: 0.002, protrusion: 0.0015}\n'
            "  - id: tray",
            '{side: "+x", offset: -0.02, width: 0.002, protrusion: 0.0015}\n'
            '          - {side: "-x", offset: -0.012, width: 0.002, protrusion: 0.0015}\n'
            "  - id: tray",
            ["runs past the end of its wall"],
        ),
        ('side: "+x", offset: -0.012', 'side: "+z", offset: -0.012', ["side", "+x"]),
    ],
)
def test_socket_keys_are_checked_where_they_are_written(
    tmp_path: Path, old: str, new: str, fragments: list[str]
) -> None:
    d = _copy(tmp_path, "cpu_placement")
    edit(d / "scene.yaml", old, new)
    out = compile_expect_error(d / "task.yaml", *fragments)
    assert "scene.yaml:" in out


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        ("travel: 0.0015, tab_height", "travel: 0.005, tab_height", ["less than the slot's depth"]),
        ("tab_reach: 0.0025}", "tab_reach: 0.07}", ["reaches past the slot's middle"]),
        ("latch: {force_n: 10.0", "latch: {force_n: 400.0", ["force_n", "40"]),
        (  # a latch on the tray's plain slot's type changed to a bore
            "      - {id: slot, type: slot, pose: {pos: [0, 0, 0.015], rpy_deg: [180, 0, 90]},\n"
            "         width: 0.0016, length: 0.135, depth: 0.008, chamfer: 0.0005}",
            "      - {id: slot, type: bore, pose: {pos: [0, 0, 0.015], rpy_deg: [180, 0, 90]},\n"
            "         diameter: 0.01, depth: 0.008,\n"
            "         latch: {force_n: 5.0, travel: 0.001, tab_height: 0.005, tab_reach: 0.001}}",
            ["latch describes a latching slot"],
        ),
    ],
)
def test_latches_are_checked_where_they_are_written(
    tmp_path: Path, old: str, new: str, fragments: list[str]
) -> None:
    d = _copy(tmp_path, "ram_insertion")
    edit(d / "scene.yaml", old, new)
    out = compile_expect_error(d / "task.yaml", *fragments)
    assert "scene.yaml:" in out


SOCKET = {"width": 0.0406, "length": 0.0406}
KEY = {"side": "+x", "offset": -0.012, "width": 0.002, "protrusion": 0.0015}


def test_keys_count_in_a_sockets_turn_symmetry() -> None:
    assert yaw_symmetry_deg(SOCKET) == 90.0
    assert yaw_symmetry_deg(SOCKET | {"keys": [KEY]}) == 360.0
    # two tabs at the same offset on opposite walls: still one way round only
    assert yaw_symmetry_deg(SOCKET | {"keys": [KEY, KEY | {"side": "-x"}]}) == 360.0
    # opposite walls at opposite offsets: a half turn maps it onto itself
    assert (
        yaw_symmetry_deg(SOCKET | {"keys": [KEY, KEY | {"side": "-x", "offset": 0.012}]}) == 180.0
    )
    four = [KEY | {"side": s, "offset": 0.0} for s in ("+x", "-x", "+y", "-y")]
    assert yaw_symmetry_deg(SOCKET | {"keys": four}) == 90.0


def test_a_part_in_a_keyed_socket_is_drawn_the_right_way_round_within_its_play() -> None:
    rng = np.random.default_rng(0)
    cpu = {"geometry": {"type": "box", "size": [0.04, 0.04, 0.0045]}}
    keyed = SOCKET | {"keys": [KEY]}
    yaws = [seat_yaw(rng, cpu, keyed, 180.0, 0.0001, 0.0001) for _ in range(300)]
    assert max(abs(y) for y in yaws) < 1.0  # 0.3 mm of play a side over 40 mm: < 1 deg
    plain = [seat_yaw(rng, cpu, SOCKET, 180.0, 0.0001, 0.0001) for _ in range(300)]
    assert {round(y / 90.0) % 4 for y in plain} == {0, 1, 2, 3}  # unkeyed: any quarter turn


def test_a_thin_board_counts_as_held_down_to_half_its_width() -> None:
    """A 1.2 mm board squeezed between the pads reads under the calibration's 1 mm
    'holding nothing' width; its grasp and lift guards take half its width instead."""
    from costream_compiler.compiler import compile_task

    def widths(name: str) -> set[float]:
        plan = compile_task(EXAMPLES / name / "task.yaml")
        return {
            g.min_width_m
            for st in plan.stages
            for g in (*st.guards.success, *st.guards.failure)
            if g.type in ("object_in_gripper", "grasp_lost")
        }

    assert widths("ram_insertion") == {0.0006}
    assert widths("gpu_insertion") == {0.001}  # a 12 mm card: the calibration's
