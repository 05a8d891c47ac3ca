"""The world judge fails what did not happen in the true world (real compiler, real MuJoCo).

The judge's world states are made physically: the drill bit is put where a failed insertion
would leave it, the hand opens, MuJoCo lets the bit fall or pushes it, and the judge reads
only the simulated world (never the plan's claims) — at the end of the insertion, before the
hand opens, and after release.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from costream_compiler.compiler import compile_task
from costream_plan.io import seal
from costream_plan.se3 import SE3
from costream_runtime.backend import Command
from costream_runtime.robot_model import RobotModel
from costream_runtime.run import RunOptions, run_plan_sim
from costream_runtime.sim.mujoco_backend import MujocoBackend
from costream_runtime.success import JudgeTolerances, WorldRecord, judge

from .panda_sim_utils import pd_tau

TASK = Path(__file__).parents[2] / "examples" / "drill_insertion" / "task.yaml"


@pytest.fixture(scope="module")
def plan() -> Any:
    return compile_task(TASK)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


def _stage(plan: Any, name: str) -> dict[str, Any]:
    return next(s for s in plan.model_dump(mode="json")["stages"] if s["name"] == name)


def _place_bit(b: MujocoBackend, plan: Any, depth_m: float, tilt_deg: float) -> None:
    """Put the bit's tip ``depth_m`` into the true bore, tilted about the bore's x axis."""
    scene = plan.scene.model_dump(mode="json")
    fixture = next(o for o in scene["objects"] if o["id"] == "fixture")
    bit = next(o for o in scene["objects"] if o["id"] == "drill_bit")
    T_W_bore = b.true_object_pose("fixture") @ SE3.from_dict(fixture["affordances"][0]["pose"])
    T_obj_tip = SE3.from_dict(bit["affordances"][0]["pose"])
    T_bore_tip = SE3.from_rpy_deg([0, 0, depth_m], [tilt_deg, 0, 0])
    T_W_obj = T_W_bore @ T_bore_tip @ T_obj_tip.inverse()
    a = b.info.object_qposadr["drill_bit"]
    b.data.qpos[a : a + 3] = T_W_obj.translation
    b.data.qpos[a + 3 : a + 7] = T_W_obj.quat_wxyz
    b.data.qvel[b.info.object_dofadr["drill_bit"] :][:6] = 0.0


def _tick(b: MujocoBackend, robot: RobotModel, q: np.ndarray, rec: WorldRecord, i: int) -> None:
    s = b.read()
    robot.update(s.q, s.dq)
    rec.sample(i)
    b.apply(Command(pd_tau(robot, s.q, s.dq, q), 0.08, 0.0))


def _world(plan, robot, depth_m: float, tilt_deg: float, push_n: float = 0.0) -> dict[str, Any]:
    """Stages up to the insertion end with the bit where a failed insertion left it (pushed
    down with ``push_n`` during the insertion); then the release and retreat stages let the
    world run on with the hand open."""
    b = MujocoBackend(plan.scene.model_dump(mode="json"), seed=0, torque_noise_std_Nm=0.0)
    q = b.read().q
    rec = WorldRecord(plan, b, JudgeTolerances())
    insert, release = _stage(plan, "insert")["index"], _stage(plan, "release")["index"]
    for i in range(insert):
        _tick(b, robot, q, rec, i)
    _place_bit(b, plan, depth_m, tilt_deg)
    # the insertion ends now (one tick: the bit has no time to fall before the hand would
    # open), or after 60 ms of pushing the bit down
    for _ in range(60 if push_n else 1):
        if push_n:
            b.apply_object_wrench("drill_bit", [0, 0, -push_n, 0, 0, 0], 0.001)
        _tick(b, robot, q, rec, insert)
    for i in range(release, len(plan.stages)):
        for _ in range(400):
            _tick(b, robot, q, rec, i)
    return judge(plan, b, rec, completed=True)


def test_a_bit_stopped_short_and_dropped_fails(plan, robot):
    w = _world(plan, robot, depth_m=0.0007, tilt_deg=0.0)
    (c,) = w["checks"]
    assert not w["ok"] and w["failed_stage"] == "insert"
    assert c["in_place"]["depth_m"] < 0.002 and not c["in_place"]["ok"]
    # after release it fell to the bottom of the bore: the final state alone looked fine
    assert c["after_release"]["depth_m"] == pytest.approx(0.03, abs=1e-3)
    assert c["after_release"]["fell_m"] > 0.02
    assert any("depth 0.70 mm, planned 20.00" in r for r in w["reasons"])


def test_a_bit_at_depth_passes(plan, robot):
    w = _world(plan, robot, depth_m=0.0198, tilt_deg=0.0)
    assert w["ok"], w["reasons"]
    assert w["checks"][0]["after_release"]["let_go"]


def test_a_bit_released_tilted_fails(plan, robot):
    w = _world(plan, robot, depth_m=-0.002, tilt_deg=10.0)
    c = w["checks"][0]
    assert not w["ok"]
    assert c["in_place"]["tilt_deg"] == pytest.approx(10.0, abs=0.5)
    assert any("in place: tilt 10." in r for r in w["reasons"])
    assert not c["after_release"]["ok"]  # it fell over at the mouth of the bore


def test_a_true_force_above_the_guard_limit_fails(plan, robot):
    limit = _stage(plan, "insert")["bounds"]["force_n"]
    w = _world(plan, robot, depth_m=0.0299, tilt_deg=0.0, push_n=2.5 * limit)
    f = next(f for f in w["stage_forces"] if f["stage"] == "insert")
    assert f["true_peak_force_n"] > limit and not f["ok"]
    assert any("true contact force" in r and "insert" in r for r in w["reasons"])
    # the other stages' true forces stayed under their limits
    assert all(f["ok"] for f in w["stage_forces"] if f["stage"] != "insert")


def test_a_stage_out_of_reach_is_not_done_and_only_stages_that_ran_are_judged(plan):
    far = plan.model_dump(mode="json")
    st = far["stages"][0]
    # 0.5 m further out (x = 1 m): inside the envelope's workspace sphere, beyond the reach
    # of the arm, so only the attempt can show it (the compile-time IK check refuses such a
    # task; this plan is edited afterwards)
    st["anchor"]["pos"][0] += 0.5
    far["stages"] = [st]
    far = seal(far)
    summary = run_plan_sim(far, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    (stage,) = summary["stages"]
    assert stage["outcome"] == "safe_stop" and not summary["task_success"]
    assert summary["failed_stage"] == "pre_grasp" and "timeout" in summary["failure_reason"]
    assert [f["stage"] for f in summary["world"]["stage_forces"]] == ["pre_grasp"]
    assert summary["world"]["checks"] == []
    assert math.isfinite(summary["world"]["true_peak_force_n"])


def test_yaw_is_judged_modulo_the_targets_symmetry() -> None:
    from costream_runtime.success import _wrap_deg, yaw_symmetry_deg

    assert yaw_symmetry_deg({"diameter": 0.0085}) is None
    assert yaw_symmetry_deg({"width": 0.0108, "length": 0.0108}) == 90.0
    assert yaw_symmetry_deg({"width": 0.01, "length": 0.03}) == 180.0
    assert _wrap_deg(-177.5, 90.0) == pytest.approx(2.5)
    assert _wrap_deg(-177.5, 180.0) == pytest.approx(2.5)
    assert _wrap_deg(40.0, 90.0) == pytest.approx(40.0)  # a real 40 deg error stays one
    assert _wrap_deg(95.0, 180.0) == pytest.approx(-85.0)


def test_the_worlds_support_of_a_held_parts_weight_is_not_a_robot_force() -> None:
    """A part resting on the table while the hand closes on it: the table carries its
    weight (not counted); pushed down with 12 N it is 12 N; dragged sideways with 5 N,
    5 N; carried in the air, 0."""
    import mujoco

    from costream_runtime.sim.true_forces import TrueForceMeter

    xml = """<mujoco><option gravity="0 0 -9.81" timestep="0.001"/><worldbody>
      <geom name="table" type="plane" size="1 1 0.1"/>
      <body name="part" pos="0 0 0.0101"><freejoint/>
        <geom name="box" type="box" size="0.01 0.01 0.01" mass="0.5"/></body>
      </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    part = m.body("part").id
    box = m.geom("box").id
    weight = 0.5 * 9.81
    meter = TrueForceMeter(m, d, np.array([], dtype=int))

    def settle(push: np.ndarray) -> float:
        for _ in range(400):
            d.xfrc_applied[part, :3] = push
            mujoco.mj_step(m, d)
        return meter.force_n((box,), weight)

    assert settle(np.zeros(3)) < 0.05 * weight
    assert settle(np.array([0.0, 0.0, -12.0])) == pytest.approx(12.0, rel=0.05)
    d.qpos[:] = [0, 0, 0.5, 1, 0, 0, 0]
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    assert meter.force_n((box,), weight) == 0.0  # in the air: no contact at all


def test_the_true_force_reads_a_held_cloth_by_its_flex() -> None:
    """Flex contacts name the flex, not a geom (MuJoCo's geom -1): a cloth lying on the
    table is no force on a robot whose geom happens to come last; held, the table's
    support of its weight is taken off; pushed down with 3 N, it reads 3 N."""
    import mujoco

    from costream_runtime.sim.true_forces import TrueForceMeter

    xml = """<mujoco><option gravity="0 0 -9.81" timestep="0.001"/><worldbody>
      <geom name="table" type="plane" size="1 1 0.1"/>
      <flexcomp name="cloth" type="grid" count="5 5 1" spacing="0.02 0.02 0.02"
          pos="0 0 0.0021" radius="0.002" dim="2" mass="0.1">
        <contact condim="3" selfcollide="none"/><edge equality="true"/></flexcomp>
      <body name="hand" pos="0.5 0 0.5"><geom name="last" type="sphere" size="0.01"/></body>
      </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    for _ in range(300):
        mujoco.mj_step(m, d)
    assert d.ncon > 0 and (d.contact.geom[: d.ncon] == -1).any()
    meter = TrueForceMeter(m, d, np.array([m.geom("last").id]))
    assert meter.force_n() == 0.0  # the cloth's contacts are not the robot's
    cloth = (meter.flex_side_id(0),)
    weight = 0.1 * 9.81
    assert meter.force_n(cloth) == pytest.approx(weight, rel=0.05)  # the table holds it up
    assert meter.force_n(cloth, weight) < 0.05 * weight
    verts = m.flex_vertbodyid[m.flex_vertadr[0] : m.flex_vertadr[0] + m.flex_vertnum[0]]
    for _ in range(300):
        d.xfrc_applied[verts, 2] = -3.0 / len(verts)
        mujoco.mj_step(m, d)
    assert meter.force_n(cloth, weight) == pytest.approx(3.0, rel=0.05)


def test_the_windowed_true_force_averages_the_vector_so_chatter_cancels() -> None:
    """A push alternating +-20 N sideways every tick (a stiff contact chattering) has a
    windowed force of a few newtons, though single ticks read over 10 N; a sustained
    12 N push down reads 12 N over the window."""
    import mujoco

    from costream_runtime.sim.true_forces import TrueForceMeter

    xml = """<mujoco><option gravity="0 0 -9.81" timestep="0.001"/><worldbody>
      <geom name="table" type="plane" size="1 1 0.1" friction="2 0.005 0.0001"/>
      <body name="part" pos="0 0 0.0101"><freejoint/>
        <geom name="box" type="box" size="0.01 0.01 0.01" mass="0.5"/></body>
      </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    part, box = m.body("part").id, m.geom("box").id
    weight = 0.5 * 9.81
    meter = TrueForceMeter(m, d, np.array([], dtype=int), window_s=0.01)
    for _ in range(300):
        mujoco.mj_step(m, d)
    for k in range(200):
        d.xfrc_applied[part, :3] = [20.0 if k % 2 else -20.0, 0.0, 0.0]
        mujoco.mj_step(m, d)
        meter.sample(0, (box,), weight)
    assert meter.peak_raw_n[0] > 10.0  # each tick, friction pushes back
    assert meter.peak_n[0] < 0.4 * meter.peak_raw_n[0]  # over 10 ms it mostly cancels
    for _ in range(200):
        d.xfrc_applied[part, :3] = [0.0, 0.0, -12.0]
        mujoco.mj_step(m, d)
        meter.sample(1, (box,), weight)
    assert meter.peak_n[1] == pytest.approx(12.0, rel=0.1)


def test_a_part_seated_off_centre_within_its_cavitys_play_is_in_place():
    """A 100 mm card in a 102 mm slot may rest 1 mm off centre along the slot; the judge
    takes the cavity's play on top of its lateral tolerance, and nothing beyond it."""
    from costream_runtime.success import JudgeTolerances, _pose_check, cavity_play_m

    card = {"type": "box", "size": [0.1, 0.012, 0.06]}
    slot = {"width": 0.0135, "length": 0.102}
    R = SE3.from_rpy_deg([0, 0, 0], [0, 0, 90]).rotation  # the card's length along the slot's y
    play = cavity_play_m(card, R, slot)
    assert play == pytest.approx((0.00075, 0.001), abs=1e-9)
    bit = {"type": "cylinder", "radius": 0.004, "height": 0.07}
    assert cavity_play_m(bit, np.eye(3), {"diameter": 0.0085})[0] == pytest.approx(0.00025)
    assert cavity_play_m({"type": "mesh"}, np.eye(3), slot) == (0.0, 0.0)

    tol = JudgeTolerances()
    goal = SE3.from_translation([0, 0, 0.006])
    tgt = SE3.identity()

    def check(dy: float, play_m):
        tool = SE3.from_translation([0.0, dy, 0.006])
        return _pose_check(tool, tgt, goal, 180.0, tol, play_m)[1]

    assert check(tol.lateral_m + 0.0008, play) == []  # within the play + tolerance
    assert check(tol.lateral_m + 0.0012, play)  # beyond them
    assert check(tol.lateral_m + 0.0008, (0.0, 0.0))  # no play: as before
