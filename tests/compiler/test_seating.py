"""A part `in` a better-known seat is located by the seat (axis and floor), and the
randomised world keeps a contained part within what its seat admits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from costream_compiler.evaluation.world_draw import seat_yaw
from costream_compiler.loader import load_task
from costream_compiler.schema.common import Pose
from costream_compiler.seating import seat_parts
from costream_plan.se3 import SE3

REPO = Path(__file__).resolve().parents[2]
DRILL = REPO / "examples" / "drill_insertion" / "task.yaml"


def _moved(scene, oid: str, dp: list[float], rpy_deg: list[float]):
    objs = []
    for o in scene.objects:
        if o.id == oid:
            T = SE3.from_translation(dp) @ o.pose.to_se3() @ SE3.from_rpy_deg([0, 0, 0], rpy_deg)
            o = o.model_copy(
                update={"pose": Pose(pos=T.translation.tolist(), quat_wxyz=T.quat_wxyz.tolist())}
            )
        objs.append(o)
    return scene.model_copy(update={"objects": objs})


def test_a_mis_perceived_bit_in_its_holder_is_put_on_the_socket_axis_and_floor() -> None:
    scene = load_task(DRILL).task.scene
    nominal = {o.id: o.pose.to_se3() for o in scene.objects}["drill_bit"]
    seen = _moved(scene, "drill_bit", [0.0012, -0.0008, 0.0015], [0.8, -0.5, 37.0])
    fused, notes = seat_parts(seen)
    bit = {o.id: o for o in fused.objects}["drill_bit"].pose.to_se3()
    np.testing.assert_allclose(bit.translation, nominal.translation, atol=1e-9)
    assert abs(bit.rotation[2, 2]) == pytest.approx(1.0, abs=1e-12)  # axis on the bore's
    yaw = np.degrees(np.arctan2(bit.rotation[1, 0], bit.rotation[0, 0]))
    assert yaw == pytest.approx(37.0, abs=0.5)  # the turn about the axis stays perceived
    assert any("located by its seat 'bit_holder.socket_bore'" in n for n in notes)


def test_a_part_perception_puts_far_from_the_seat_is_left_as_perceived() -> None:
    scene = load_task(DRILL).task.scene
    seen = _moved(scene, "drill_bit", [0.02, 0.0, 0.0], [0, 0, 0])
    fused, notes = seat_parts(seen)
    assert fused is seen
    assert any("left as perceived" in n and "more than" in n for n in notes)


def test_a_square_peg_in_a_square_socket_turns_only_by_its_play() -> None:
    rng = np.random.default_rng(1)
    peg = {"geometry": {"type": "box", "size": [0.01, 0.01, 0.07]}}
    socket = {"width": 0.012, "length": 0.012}
    yaws = np.array([seat_yaw(rng, peg, socket, 180.0, 0.0004, -0.0003) for _ in range(400)])
    off = (yaws + 45.0) % 90.0 - 45.0
    # 10 mm square in 12 mm, 0.4 / 0.3 mm off centre: a few degrees of play, never 45
    assert np.abs(off).max() < 9.0 and np.abs(off).max() > 1.0
    assert len({round(y / 90.0) % 4 for y in yaws}) == 4  # any of the four quarter turns
    rod = {"geometry": {"type": "cylinder", "radius": 0.004, "height": 0.07}}
    free = [seat_yaw(rng, rod, {"diameter": 0.0095}, 180.0, 0.0, 0.0) for _ in range(200)]
    assert max(free) > 150.0 and min(free) < -150.0  # a round part turns freely


SQUARE_PEG = REPO / "examples" / "square_peg_insertion" / "task.yaml"


# turns the 12 mm holder admits for the 10 mm peg (up to about +-11 deg); a peg seen turned
# further cannot stand in it, and the compiler refuses that scene (feasibility_platform.py)
@pytest.mark.parametrize("turn_deg", [9.0, -8.0])
def test_a_square_peg_perceived_turned_is_brought_square_to_the_hole(turn_deg) -> None:
    """The approach leaves the turn about the hole's axis free (written for round parts);
    for a square hole the compiled approach still lands the peg on a quarter turn of the
    hole's sides, so a peg picked turned 9 deg does not arrive 9 deg off at the mouth."""
    import dataclasses

    from costream_compiler.compiler import compile_loaded
    from costream_compiler.loader import load_task as load
    from costream_plan.symmetry import turn_deg as turn

    lt = load(SQUARE_PEG)
    seen = _moved(lt.task.scene, "square_peg", [0, 0, 0], [0, 0, turn_deg])
    plan = compile_loaded(dataclasses.replace(lt, task=lt.task.model_copy(update={"scene": seen})))
    st = {s.name: s for s in plan.stages}
    down = SE3.from_rpy_deg([0, 0, 0], [180.0, 0.0, 0.0]).rotation  # the grasp's TCP, unturned
    grasp_turn = turn(np.eye(3), st["grasp"].goal_tcp_W.to_se3().rotation @ down.T)
    assert abs((grasp_turn - turn_deg + 45.0) % 90.0 - 45.0) < 0.5  # picked as seen
    hole = {o.id: o for o in plan.scene.objects}["fixture"].pose.to_se3()
    approach = st["approach"]
    off = turn(hole.rotation, approach.anchor.to_se3().rotation)
    assert abs((off + 45.0) % 90.0 - 45.0) < 1e-6
    terms = [t for t in approach.grounding.problem if t.type == "orientation_align"]
    assert terms and terms[0].turn_symmetry_deg == 90.0


def test_a_round_bore_keeps_the_free_turn() -> None:
    from costream_compiler.compiler import compile_loaded

    plan = compile_loaded(load_task(DRILL))
    terms = [
        t
        for s in plan.stages
        for t in s.grounding.problem
        if t.type == "orientation_align" and t.free_axis
    ]
    assert terms and all(t.turn_symmetry_deg is None for t in terms)


GPU = REPO / "examples" / "gpu_insertion" / "task.yaml"
CUP = REPO / "examples" / "cup_to_plate" / "task.yaml"


def test_a_card_perceived_low_and_tilted_on_the_table_rests_on_it() -> None:
    """A part on the table takes its height and tilt from the table's plane: a card
    perceived 2.4 mm low (it would be grasped 2.4 mm further down its edge than planned,
    and inserted that much short) and tilted 1.2 deg stands on z = 0, upright, where it was
    perceived on the table and turned as perceived about the vertical."""
    from costream_compiler.seating import rest_on_table

    scene = load_task(GPU).task.scene
    seen = _moved(scene, "gpu", [0.003, -0.002, -0.0024], [0.9, -0.8, 11.0])
    fused, notes = rest_on_table(seen)
    card = {o.id: o for o in fused.objects}["gpu"].pose.to_se3()
    before = {o.id: o for o in seen.objects}["gpu"].pose.to_se3()
    assert card.translation[2] == pytest.approx(0.03, abs=1e-9)  # 60 mm card on z = 0
    np.testing.assert_allclose(card.translation[:2], before.translation[:2], atol=1e-12)
    assert card.rotation[2, 2] == pytest.approx(1.0, abs=1e-12)  # upright
    yaw = np.degrees(np.arctan2(card.rotation[1, 0], card.rotation[0, 0]))
    assert yaw == pytest.approx(11.0, abs=0.2)
    assert any("'gpu' rests on the table" in n and "+2.40 mm up" in n for n in notes)
    # a fixture (the motherboard) is never moved
    assert {o.id: o for o in fused.objects}["motherboard"] == {o.id: o for o in seen.objects}[
        "motherboard"
    ]


def test_parts_not_resting_flat_on_the_table_are_left_as_perceived() -> None:
    from costream_compiler.seating import rest_on_table

    scene = load_task(GPU).task.scene
    # 20 mm up: on something else, or in the air (beyond 3 sigma of 2 mm + tilt lever)
    high = _moved(scene, "gpu", [0.0, 0.0, 0.02], [0, 0, 0])
    fused, notes = rest_on_table(high)
    assert fused is high and not any("'gpu'" in n for n in notes)
    # leaning 15 deg (3 sigma of 1.5 deg is 4.5): leaning on something, not resting flat
    leaning = _moved(scene, "gpu", [0.0, 0.0, -0.0075], [15.0, 0, 0])
    fused, notes = rest_on_table(leaning)
    assert fused is leaning
    assert any("'gpu' on the table: left as perceived (tilted 15.0 deg" in n for n in notes)
    # a part `in` a holder is the seat's business (the drill bit)
    drill = load_task(DRILL).task.scene
    bit = _moved(drill, "drill_bit", [0.0, 0.0, -0.001], [0.5, 0, 0])
    assert rest_on_table(bit)[0] is bit


def test_a_cylinder_rests_on_its_end_or_on_its_side() -> None:
    from costream_compiler.seating import rest_on_table

    scene = load_task(CUP).task.scene
    cup = {o.id: o for o in scene.objects}["cup"]
    h = cup.geometry.height
    seen = _moved(scene, "cup", [0.0, 0.0, 0.0015], [1.0, 0.5, 0.0])
    T = {o.id: o for o in rest_on_table(seen)[0].objects}["cup"].pose.to_se3()
    assert T.rotation[2, 2] == pytest.approx(1.0, abs=1e-12)
    assert T.translation[2] == pytest.approx(h / 2, abs=1e-9)
    # the same cup perceived lying on its side, 1 deg off horizontal, 1 mm high
    z_side = cup.geometry.radius + 0.001 - cup.pose.to_se3().translation[2]
    side = _moved(scene, "cup", [0.0, 0.0, z_side], [91.0, 0.0, 0.0])
    T = {o.id: o for o in rest_on_table(side)[0].objects}["cup"].pose.to_se3()
    assert T.rotation[2, 2] == pytest.approx(0.0, abs=1e-12)  # axis horizontal
    assert T.translation[2] == pytest.approx(cup.geometry.radius, abs=1e-9)


def test_every_example_compiles_to_the_same_plan_as_written() -> None:
    """The rest is the identity on a scene as written (parts modelled resting flat)."""
    from costream_compiler.seating import rest_on_table

    for task in sorted((REPO / "examples").glob("*/task.yaml")):
        scene = load_task(task).task.scene
        assert rest_on_table(scene)[0] is scene, task.parent.name


def test_a_cloth_on_the_table_is_left_as_perceived_and_says_so() -> None:
    from costream_compiler.seating import rest_on_table

    scene = load_task(REPO / "examples" / "clothes_to_box" / "task.yaml").task.scene
    seen = _moved(scene, "towel", [0.0, 0.0, 0.0015], [1.0, 0.0, 0.0])
    fused, notes = rest_on_table(seen)
    assert fused is seen
    said = "left as perceived (a cloth need not lie flat)"
    assert any("'towel'" in n and said in n for n in notes)
