"""Bad input through the CLI: located message, valid choices, exit 2, no plan written."""

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app

runner = CliRunner()
SENTINEL = '{"existing": "plan"}\n'


def compile_expect_error(task: Path, *fragments: str) -> str:
    out = task.parent / "plan.json"
    out.write_text(SENTINEL)
    r = runner.invoke(app, ["compile", str(task), "-o", str(out)])
    text = r.output
    assert r.exit_code == 2, text
    assert out.read_text() == SENTINEL, "an existing plan was touched by a failed compile"
    assert not list(task.parent.glob(".plan.json.*")), "temp file left behind"
    for frag in fragments:
        assert frag in text, f"{frag!r} not in:\n{text}"
    return text


def edit(path: Path, old: str, new: str, count: int = 1) -> None:
    s = path.read_text()
    assert old in s, old
    path.write_text(s.replace(old, new, count))


def has_location(text: str, fname: str) -> bool:
    return re.search(re.escape(fname) + r":\d+:\d+: ", text) is not None


def test_yaml_syntax_error(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "    kind: grasp\n", "    kind: [grasp\n")
    text = compile_expect_error(t, "YAML syntax error")
    assert has_location(text, "task.yaml")


def test_empty_file(drill_dir):
    t = drill_dir / "task.yaml"
    t.write_text("# nothing here\n")
    compile_expect_error(t, "empty file")


def test_wrong_type(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "params: {height_m: 0.08}", "params: {height_m: high}")
    text = compile_expect_error(t, "stages[2].execution.params.height_m", "expected a number")
    assert has_location(text, "task.yaml")


def test_unknown_field_lists_valid_fields(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "    gripper: close\n", "    gripper: close\n    gains: {kp: 5}\n")
    text = compile_expect_error(
        t, "stages[1].gains", "unknown field 'gains'", "valid choices", "execution"
    )
    assert has_location(text, "task.yaml")


def test_unknown_profile_id_lists_profiles(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "controller_profile: compliant_insertion", "controller_profile: soft_insert")
    text = compile_expect_error(
        t,
        "stages[4].execution.controller_profile",
        "soft_insert",
        "compliant_insertion",
        "free_space",
        "surface_wiping",
    )
    line = int(re.search(r"task\.yaml:(\d+):\d+", text).group(1))
    assert "soft_insert" in t.read_text().splitlines()[line - 1]


def test_unknown_guard_profile(drill_dir):
    t = drill_dir / "task.yaml"
    edit(
        t,
        "profile: rigid_insertion\n      success: [depth_reached]",
        "profile: rigid\n      success: [depth_reached]",
    )
    compile_expect_error(t, "stages[4].guards.profile", "rigid_insertion", "delicate_placement")


@pytest.mark.parametrize(
    ("old", "new", "frag", "choice"),
    [
        (
            "target: fixture.bore\n    objective: {relation: insert_into}",
            "target: fixtur.bore\n    objective: {relation: insert_into}",
            "unknown object 'fixtur'",
            "fixture",
        ),
        (
            "target: fixture.bore\n    objective: {relation: insert_into}",
            "target: fixture.hole\n    objective: {relation: insert_into}",
            "no grasp or affordance 'hole'",
            "bore",
        ),
        (
            "tool: drill_bit.tip, grounding: calibrated_fixture}\n"
            "    execution:\n      template: insertion",
            "tool: drill_bit.point, grounding: calibrated_fixture}\n"
            "    execution:\n      template: insertion",
            "no grasp or affordance 'point'",
            "tip",
        ),
    ],
)
def test_missing_references(drill_dir, old, new, frag, choice):
    t = drill_dir / "task.yaml"
    edit(t, old, new)
    text = compile_expect_error(t, frag, choice)
    assert has_location(text, "task.yaml")


@pytest.mark.parametrize(
    ("quat", "frag"),
    [("[0, 0, 0, 0]", "quaternion is zero"), ("[1, 0, 0, 0.5]", "not unit")],
)
def test_bad_quaternions(drill_dir, quat, frag):
    s = drill_dir / "scene.yaml"
    edit(
        s,
        "pose: {pos: [0.5, 0.15, 0.025], quat_wxyz: [1, 0, 0, 0]}",
        f"pose: {{pos: [0.5, 0.15, 0.025], quat_wxyz: {quat}}}",
    )
    text = compile_expect_error(drill_dir / "task.yaml", frag, "objects[0].pose.quat_wxyz")
    assert has_location(text, "scene.yaml")


@pytest.mark.parametrize("bad", [".nan", ".inf", "-.inf"])
def test_nan_and_infinity(drill_dir, bad):
    s = drill_dir / "scene.yaml"
    edit(s, "mass: 0.03", f"mass: {bad}")
    compile_expect_error(drill_dir / "task.yaml", "objects[2].mass", "finite")


def test_both_rotations(drill_dir):
    s = drill_dir / "scene.yaml"
    edit(s, "quat_wxyz: [1, 0, 0, 0]}", "quat_wxyz: [1, 0, 0, 0], rpy_deg: [0, 0, 0]}")
    compile_expect_error(
        drill_dir / "task.yaml", "both of 'quat_wxyz' and 'rpy_deg'", "objects[0].pose"
    )


def test_neither_rotation(drill_dir):
    s = drill_dir / "scene.yaml"
    edit(
        s,
        "pose: {pos: [0.5, 0.15, 0.025], quat_wxyz: [1, 0, 0, 0]}",
        "pose: {pos: [0.5, 0.15, 0.025]}",
    )
    compile_expect_error(drill_dir / "task.yaml", "neither of 'quat_wxyz' and 'rpy_deg'")


def test_duplicate_object(drill_dir):
    s = drill_dir / "scene.yaml"
    edit(s, "  - id: bit_holder", "  - id: fixture")
    compile_expect_error(drill_dir / "task.yaml", "duplicate object id 'fixture'", "objects[1].id")


def test_duplicate_stage(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "  - name: lift\n", "  - name: grasp\n")
    compile_expect_error(t, "duplicate stage name 'grasp'", "stages[2].name")


def test_duplicate_yaml_key(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "platform: franka_panda\n", "platform: franka_panda\nplatform: franka_panda\n")
    compile_expect_error(t, "duplicate key 'platform'")


def test_frame_cycle(drill_dir):
    s = drill_dir / "scene.yaml"
    edit(
        s,
        "predicates:",
        "frames:\n  - {id: a, parent: b, pose: {pos: [0, 0, 0], rpy_deg: [0, 0, 0]}}\n"
        "  - {id: b, parent: a, pose: {pos: [0, 0, 0], rpy_deg: [0, 0, 0]}}\npredicates:",
    )
    compile_expect_error(drill_dir / "task.yaml", "frame cycle: a -> b -> a")


def test_billion_laughs_fast(drill_dir):
    import time

    t = drill_dir / "task.yaml"
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 10):
        lines.append(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]")
    t.write_text("\n".join(lines) + "\n")
    t0 = time.perf_counter()
    compile_expect_error(t, "alias bomb")
    # a hang guard, not a speed target: expanding the bomb would take hours and gigabytes
    assert time.perf_counter() - t0 < 20.0


def test_oversized_file(drill_dir):
    t = drill_dir / "task.yaml"
    t.write_text("instruction: x\n" + "#" * 80 + "\n" * 1 + ("# pad\n" * 200_000))
    compile_expect_error(t, "over the", "limit")


def test_scene_path_escapes_folder(drill_dir, tmp_path):
    (tmp_path / "outside.yaml").write_text((drill_dir / "scene.yaml").read_text())
    t = drill_dir / "task.yaml"
    edit(t, "scene: scene.yaml", "scene: ../outside.yaml")
    compile_expect_error(t, "leaves the task's folder", "scene")


def test_binary_file(drill_dir):
    t = drill_dir / "task.yaml"
    t.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    compile_expect_error(t, "binary file")


def test_wrong_stage_kind_lists_kinds(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "    kind: lift\n", "    kind: hoist\n")
    compile_expect_error(t, "stages[2].kind", "hoist", "lift", "insert")


def test_kind_requires_target(drill_dir):
    t = drill_dir / "task.yaml"
    edit(t, "    kind: insert\n    target: fixture.bore\n", "    kind: insert\n")
    compile_expect_error(t, "missing required field 'target'", "stages[4]")


def test_json_error_format_for_llm_repair(drill_dir):
    import json

    t = drill_dir / "task.yaml"
    edit(t, "controller_profile: compliant_insertion", "controller_profile: soft_insert")
    r = runner.invoke(app, ["compile", str(t), "--format", "json", "-o", str(drill_dir / "p.json")])
    assert r.exit_code == 2
    doc = json.loads(r.output)
    assert doc["ok"] is False
    err = doc["errors"][0]
    assert err["path"] == "stages[4].execution.controller_profile"
    assert err["line"] > 0 and err["column"] > 0
    assert "compliant_insertion" in err["choices"]
    assert not (drill_dir / "p.json").exists()
