"""A cloth in the Scene Summary: its schema, errors located in the scene file, the grasp
check (a pinch of its edge holds one layer; a pinch beside it closes on nothing), and the
put_into template compiling to a plan that lets go above the container's opening."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from costream_compiler.compiler import compile_task
from costream_compiler.feasibility import pad_chord
from costream_compiler.schema.scene import ClothGeometry
from costream_plan.se3 import SE3
from tests.compiler.test_cli_bad_input import compile_expect_error, edit
from tests.conftest import EXAMPLES

TOWEL = "geometry: {type: cloth, size: [0.12, 0.12], thickness: 0.004, spacing: 0.015}"


def _copy(tmp_path: Path) -> Path:
    dst = tmp_path / "clothes_to_box"
    shutil.copytree(EXAMPLES / "clothes_to_box", dst)
    return dst


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        (TOWEL, TOWEL.replace("spacing: 0.015", "spacing: 0.004"), ["961 vertices", "400"]),
        (TOWEL, TOWEL.replace("thickness: 0.004", "thickness: 0.05"), ["thickness"]),
        (TOWEL, TOWEL.replace("[0.12, 0.12]", "[0.12, 0.12, 0.004]"), ["size"]),
        ("    class: towel\n", "    class: towel\n    fixed: true\n", ["cannot be fixed"]),
        (  # a cavity in a cloth
            "    grasps:\n      # A pinch",
            "    affordances:\n      - {id: hole, type: bore, diameter: 0.01, depth: 0.002}\n"
            "    grasps:\n      # A pinch",
            ["cannot carry cavities or buttons (hole)"],
        ),
        (  # the stated share on something that is not a cavity
            "        min_inside_fraction: 0.9\n  - id: towel",
            "        min_inside_fraction: 0.9\n      - {id: lid, type: surface,"
            " min_inside_fraction: 0.5}\n  - id: towel",
            ["min_inside_fraction describes what a cavity holds"],
        ),
    ],
)
def test_cloth_errors_are_located_in_the_scene(
    tmp_path: Path, old: str, new: str, fragments: list[str]
) -> None:
    d = _copy(tmp_path)
    edit(d / "scene.yaml", old, new)
    out = compile_expect_error(d / "task.yaml", *fragments)
    assert "scene.yaml:" in out


def test_a_pinch_beside_the_cloth_closes_on_nothing(tmp_path: Path) -> None:
    d = _copy(tmp_path)
    # 60 mm beyond the edge: the open pads (80 mm) no longer reach the sheet
    edit(d / "scene.yaml", "pos: [0, -0.06, 0.008]", "pos: [0, -0.12, 0.008]")
    out = compile_expect_error(d / "task.yaml", "closes the pads on nothing")
    assert "scene.yaml:" in out


def test_an_edge_pinch_holds_one_layer() -> None:
    g = ClothGeometry(type="cloth", size=[0.12, 0.1], thickness=0.004)
    assert g.counts() == (13, 11)
    edge = SE3.from_pos_quat([0.0, -0.05, 0.008], [0, 1, 0, 0])
    assert pad_chord(g, edge) == pytest.approx(0.004)
    # above the sheet (pads' lower edges 5 mm over its top): nothing between the pads
    assert pad_chord(g, SE3.from_pos_quat([0.0, -0.05, 0.016], [0, 1, 0, 0])) == 0.0


def test_put_into_lets_go_above_the_opening() -> None:
    plan = compile_task(EXAMPLES / "clothes_to_box" / "task.yaml")
    names = [s.name for s in plan.stages]
    assert names == [
        "pre_grasp", "touch", "grasp", "lift", "transfer", "place", "release", "retreat"
    ]  # fmt: skip
    # the pinch height comes from contact: the touch may go 4 mm past the grasp frame, the
    # grasp starts where it stopped (anchored on the measured TCP at run time)
    touch, grasp = plan.stages[1], plan.stages[2]
    assert touch.guards.success[0].type == "contact_made"
    assert grasp.grounding.source == "current_pose" and grasp.gripper.command == "close"
    place = plan.stages[names.index("place")]
    assert place.relation == "place_in" and place.held_object.id == "towel"
    box = next(o for o in plan.scene.objects if o.id == "storage_box")
    mouth_z = 0.04 + 0.04  # the box's centre height plus half its height
    assert box.pose.to_se3().translation[2] + 0.04 == pytest.approx(mouth_z)
    # the hand lets go 20 mm above the mouth, centred over it
    tcp = place.goal_tcp_W.to_se3().translation
    assert tcp[2] == pytest.approx(mouth_z + 0.02, abs=1e-6)
    assert np.allclose(tcp[:2], [0.5, 0.18], atol=1e-6)
    # the lift takes the hanging towel (120 mm) clear of the box's 80 mm rim
    lift = plan.stages[names.index("lift")]
    assert lift.goal_tcp_W.to_se3().translation[2] > 0.12 + 0.08


def test_no_tactile_residual_on_a_cloth() -> None:
    from costream_compiler.tactile_observability import untrackable_reason

    geom = {"type": "cloth", "size": [0.12, 0.12], "thickness": 0.004, "spacing": 0.015}
    assert "deforms" in untrackable_reason(geom, None, SE3.identity())
