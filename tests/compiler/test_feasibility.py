"""Physically impossible tasks are refused at compile time, located, with exit code 2.

Each case edits the drill-insertion example (a real compile: schema, grounding, sampling,
IK) into one impossible variant; the unedited example must compile (test_plan covers it).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.feasibility import _check_cavity_fit
from costream_compiler.kinematics import calibrated_tcp_pose
from costream_compiler.profiles import load_calibration
from costream_compiler.reachability import Arm, solve_ik, tcp_pose
from costream_compiler.schema.scene import SceneObject
from costream_plan.se3 import SE3
from tests.compiler.test_cli_bad_input import compile_expect_error, edit

runner = CliRunner()
HOLDER_BORE = "{id: socket_bore, type: bore, pose: {pos: [0, 0, 0.015], quat_wxyz: [0, 1, 0, 0]},"


def located_in(text: str, fname: str) -> int:
    m = re.search(re.escape(fname) + r":(\d+):\d+: ", text)
    assert m, text
    return int(m.group(1))


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        (  # a second cavity overlapping the first one in the same box
            HOLDER_BORE + "\n         diameter: 0.0095, depth: 0.02, chamfer: 0.001}",
            HOLDER_BORE + "\n         diameter: 0.0095, depth: 0.02, chamfer: 0.001}\n"
            "      - {id: pocket, type: socket, pose: {pos: [0.004, 0, 0.015], "
            "quat_wxyz: [0, 1, 0, 0]}, width: 0.01, length: 0.01, depth: 0.005}",
            ["overlap, or no plane", "'socket_bore', 'pocket'"],
        ),
        (  # a tilted bore compiled and then raised in the world builder
            "{id: bore, type: bore, pose: {pos: [0, 0, 0.025], quat_wxyz: [0, 1, 0, 0]}",
            "{id: bore, type: bore, pose: {pos: [0, 0, 0.025], rpy_deg: [180, 10, 0]}",
            ["aligned with its box's axes"],
        ),
        ("diameter: 0.0085, depth: 0.03", "diameter: 0.0085, depth: 0.06", ["deeper than the"]),
        ("diameter: 0.0085, depth: 0.03", "diameter: 0.095, depth: 0.03", ["does not fit"]),
        (
            "geometry: {type: box, size: [0.06, 0.06, 0.03]}",
            "geometry: {type: cylinder, radius: 0.03, height: 0.03}",
            ["can only be cut into a box"],
        ),
        ("radius: 0.004, height: 0.07", "radius: 0.045, height: 0.07", ["wider than the gripper"]),
        ("pos: [0.5, 0.15, 0.025]", "pos: [0.5, 0.15, 0.01]", ["below the table top"]),
        ("pos: [0.45, -0.15, 0.015]", "pos: [0.53, 0.15, 0.015]", ["overlaps object"]),
        ("q: [0.0, -0.785, 0.0, -2.356", "q: [0.0, -0.785, 0.0, 0.5", ["outside the calibrated"]),
    ],
)
def test_impossible_scene_refused(drill_dir: Path, old: str, new: str, fragments: list[str]):
    scene = drill_dir / "scene.yaml"
    edit(scene, old, new)
    text = compile_expect_error(drill_dir / "task.yaml", *fragments)
    located_in(text, "scene.yaml")


def test_peg_wider_than_its_bore(drill_dir: Path) -> None:
    edit(drill_dir / "scene.yaml", "diameter: 0.0085", "diameter: 0.0075")
    text = compile_expect_error(drill_dir / "task.yaml", "8.00 mm across", "cannot enter")
    line = located_in(text, "task.yaml")
    assert "fixture.bore" in (drill_dir / "task.yaml").read_text().splitlines()[line - 1]


def test_target_out_of_reach(drill_dir: Path) -> None:
    edit(drill_dir / "scene.yaml", "pos: [0.5, 0.15, 0.025]", "pos: [0.95, 0.15, 0.025]")
    text = compile_expect_error(drill_dir / "task.yaml", "cannot reach within its joint limits")
    assert "stages[3]" in text  # the approach to the moved fixture, the first stage there


def test_coverage_too_long_is_refused_before_sampling() -> None:
    """A 1 m x 1 m wipe at 0.1 mm lanes (a 10 km path) never reaches the sampler."""
    from pydantic import ValidationError

    from costream_compiler.schema.stage import ExecutionParams

    with pytest.raises(ValidationError, match="one stage may move"):
        ExecutionParams.model_validate({"region_m": [1.0, 1.0], "lane_spacing_m": 0.0001})
    ExecutionParams.model_validate({"region_m": [0.3, 0.2], "lane_spacing_m": 0.02})


def _smooth_bit(drill_dir: Path) -> None:
    edit(
        drill_dir / "scene.yaml",
        "    surface: {relief: flutes, amplitude_mm: 0.25, period_mm: 45, starts: 2, "
        "runout_z_mm: 10.5}\n",
        "",
    )


@pytest.mark.parametrize(
    ("path", "content", "fragment"),
    [
        ("../outside.obj", None, "inside the task's folder"),
        ("/etc/hostname.obj", None, "inside the task's folder"),
        ("missing.obj", None, "not found"),
        ("scene.yaml", None, "not a mesh format"),
        ("junk.stl", b"not a mesh at all", "not a valid STL mesh"),
        ("pipe.obj", "fifo", "named pipe"),
    ],
)
def test_bad_mesh_paths(drill_dir: Path, path: str, content: bytes | str | None, fragment: str):
    if content == "fifo":
        os.mkfifo(drill_dir / path)
    elif content is not None:
        (drill_dir / path).write_bytes(content)
    edit(
        drill_dir / "scene.yaml",
        "geometry: {type: cylinder, radius: 0.004, height: 0.07}",
        f"geometry: {{type: mesh, path: '{path}'}}",
    )
    _smooth_bit(drill_dir)  # flutes need a cylinder
    text = compile_expect_error(drill_dir / "task.yaml", fragment, "geometry.path")
    located_in(text, "scene.yaml")


def test_valid_obj_mesh_passes_the_mesh_check(drill_dir: Path) -> None:
    (drill_dir / "bit.obj").write_text(
        "v 0 0 0\nv 0.008 0 0\nv 0 0.008 0\nv 0 0 0.07\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
    )
    edit(
        drill_dir / "scene.yaml",
        "geometry: {type: cylinder, radius: 0.004, height: 0.07}",
        "geometry: {type: mesh, path: bit.obj}",
    )
    _smooth_bit(drill_dir)
    out = str(drill_dir / "plan.json")
    r = runner.invoke(app, ["compile", str(drill_dir / "task.yaml"), "--format", "json", "-o", out])
    assert "geometry.path" not in r.output, r.output


# --- the cavity rule agrees with the world builder ----------------------------------------


def test_cavity_fit_agrees_with_the_world_builder() -> None:
    """The compiler restates cavities.py's room rule; both must accept the same bores."""
    from costream_runtime.sim.cavities import Region, bore_pieces, slot_pieces

    size = [0.06, 0.05, 0.04]
    for kind, dims in [("bore", d) for d in np.linspace(0.004, 0.06, 40)] + [
        ("slot", d) for d in np.linspace(0.004, 0.06, 40)
    ]:
        top = {"pos": [0, 0, 0.02], "quat_wxyz": [0, 1, 0, 0]}  # top face, z down
        aff = {"id": "c", "type": kind, "depth": 0.02, "pose": top}
        if kind == "bore":
            aff |= {"diameter": dims, "chamfer": 0.001}
        else:
            aff |= {"width": dims, "length": dims * 0.7}
        obj = SceneObject.model_validate(
            {
                "id": "o",
                "class": "box",
                "pose": {"pos": [0, 0, 0.02], "quat_wxyz": [1, 0, 0, 0]},
                "geometry": {"type": "box", "size": size},
                "mass": 1.0,
                "geometry_source": {"kind": "template"},
                "affordances": [aff],
            }
        )
        ok_compile = not _check_cavity_fit(obj, obj.affordances[0], lambda *p: None, 0, 0)
        # the cavity frame (z down from the top face) sees the box as x, y mirrored
        region = Region(-0.03, 0.03, -0.025, 0.025, 0.04)
        try:
            if kind == "bore":
                bore_pieces(dims, 0.02, 0.001, region)
            else:
                slot_pieces(dims, dims * 0.7, 0.02, region)
            ok_world = True
        except ValueError:
            ok_world = False
        assert ok_compile == ok_world, (kind, dims)


# --- inverse kinematics -------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.from_calibration(load_calibration("franka_panda"))


def test_fk_matches_the_compiler_kinematics(arm: Arm) -> None:
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(arm.q_min, arm.q_max)
        assert tcp_pose(arm, q).allclose(
            calibrated_tcp_pose(q, load_calibration("franka_panda")), atol=1e-9
        )


def test_jacobian_matches_finite_differences(arm: Arm) -> None:
    from costream_compiler.reachability import _batch_fk_jacobian
    from costream_plan.se3 import so3_log

    q = np.array(load_calibration("franka_panda").home_q) + 0.1
    p, R, J = _batch_fk_jacobian(arm, q[None])
    h = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        p2, R2, _ = _batch_fk_jacobian(arm, (q + dq)[None])
        col = np.concatenate([(p2[0] - p[0]) / h, so3_log(R2[0] @ R[0].T) / h])
        assert np.allclose(J[0][:, i], col, atol=1e-5), i


def test_ik_reaches_reachable_poses_and_refuses_far_ones(arm: Arm) -> None:
    rng = np.random.default_rng(2)
    home = np.array(load_calibration("franka_panda").home_q)
    for i in range(40):  # poses produced by FK inside the limits are reachable by definition
        sigma = 0.4 if i < 20 else 1.5  # near the home posture, then anywhere
        goal = tcp_pose(arm, np.clip(home + rng.normal(0, sigma, 7), arm.q_min, arm.q_max))
        r = solve_ik(arm, goal, [home])
        assert r.ok and tcp_pose(arm, r.q).distance(goal)[0] < 1e-3, i
        assert np.all(r.q >= arm.q_min - 1e-12) and np.all(r.q <= arm.q_max + 1e-12)
    for pos in ([1.5, 0.0, 0.1], [0.0, 0.0, -0.3], [0.95, 0.0, 0.05]):
        assert not solve_ik(arm, SE3.from_pos_quat(pos, [0, 1, 0, 0]), [home]).ok


def test_a_stage_that_could_never_finish_is_refused(tmp_path: Path) -> None:
    """A keypoint track stretched to 10^10 s: the stage bound from the calibrated speeds."""
    import json
    import shutil

    from tests.conftest import EXAMPLES

    d = tmp_path / "tracked"
    shutil.copytree(EXAMPLES / "drill_insertion_tracked", d)
    tracks = d / "approach_tracks.json"
    doc = json.loads(tracks.read_text())
    doc["t_s"] = [t * 1e10 for t in doc["t_s"]]
    tracks.write_text(json.dumps(doc))
    r = runner.invoke(app, ["compile", str(d / "task.yaml"), "-o", str(d / "plan.json")])
    assert r.exit_code == 2, r.output
    assert "more than the" in r.output and "any stage may run" in r.output
    assert re.search(r"task\.yaml:\d+:\d+: stages\[\d+\]\.execution", r.output), r.output


def test_a_mesh_travels_inside_the_plan(drill_dir: Path, tmp_path: Path) -> None:
    """The plan carries the mesh's vertices: it builds the same world from any folder,
    with the mesh file gone (a plan names no file)."""
    import json

    from costream_runtime.sim.world_builder import build_world

    cube = [(x, y, z) for x in (0, 0.04) for y in (0, 0.04) for z in (0, 0.04)]
    (drill_dir / "block.obj").write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in cube) + "f 1 2 3\nf 5 6 7\nf 1 5 2\nf 3 7 4\n"
    )
    scene = drill_dir / "scene.yaml"
    scene.write_text(
        scene.read_text().replace(
            "objects:\n",
            "objects:\n"
            "  - id: block\n"
            "    class: block\n"
            "    pose: {pos: [0.3, 0.3, 0.0], quat_wxyz: [1, 0, 0, 0]}\n"
            "    geometry: {type: mesh, path: block.obj}\n"
            "    mass: 0.2\n"
            "    geometry_source: {kind: estimated, pose_sigma_m: 0.001, pose_sigma_deg: 1.0}\n",
            1,
        )
    )
    out = tmp_path / "elsewhere" / "plan.json"
    out.parent.mkdir()
    r = runner.invoke(app, ["compile", str(drill_dir / "task.yaml"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    (drill_dir / "block.obj").unlink()
    plan = json.loads(out.read_text())
    (block,) = [o for o in plan["scene"]["objects"] if o["id"] == "block"]
    assert sorted(map(tuple, block["geometry"]["vertices"])) == sorted(cube)
    assert len(block["geometry"]["sha256"]) == 64
    model, _ = build_world(plan["scene"], base_dir=tmp_path / "nowhere")
    (m,) = [i for i in range(model.nmesh) if model.mesh(i).name != "panda_pad_mesh"]
    assert model.mesh_vertnum[m] == 8
    assert runner.invoke(app, ["verify", str(out)]).exit_code == 0


def test_a_wide_flat_part_perceived_tilted_within_its_noise_is_not_in_the_table(
    tmp_path: Path,
) -> None:
    """A 200 mm plate with 1 deg of stated tilt noise, perceived tilted 2.2 deg and 4.6 mm
    low (as a randomised trial perceived it): its rim dips 8.4 mm below the table, which the
    tilt noise explains over the plate's radius (the lever is the part's extent, not its
    half thickness); tilted 10 deg it is refused."""
    import shutil

    from costream_compiler.compiler import compile_task
    from tests.conftest import EXAMPLES

    d = tmp_path / "cup"
    shutil.copytree(EXAMPLES / "cup_to_plate", d)
    plate = "pose: {pos: [0.5, 0.15, 0.006], quat_wxyz: [1, 0, 0, 0]}"
    edit(d / "scene.yaml", plate, "pose: {pos: [0.5, 0.15, 0.0014], rpy_deg: [2.2, 0, 0]}")
    compile_task(d / "task.yaml")
    edit(
        d / "scene.yaml",
        "pose: {pos: [0.5, 0.15, 0.0014], rpy_deg: [2.2, 0, 0]}",
        "pose: {pos: [0.5, 0.15, 0.006], rpy_deg: [10, 0, 0]}",
    )
    compile_expect_error(d / "task.yaml", "'plate' reaches", "below the table top")
