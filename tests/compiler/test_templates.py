"""Stage templates: expansion, parameter checks, error locations, the drill equivalence."""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import pytest
import yaml

from costream_compiler import templates
from costream_compiler.compiler import compile_task
from costream_compiler.errors import InputError
from costream_compiler.lint.runner import lint_paths
from costream_compiler.loader import load_task

ROOT = Path(__file__).resolve().parents[2]
FIX = Path(__file__).parent / "fixtures" / "templates"
REQUIRED = {
    "pick_place",
    "peg_insertion",
    "press_latch",
    "press_button",
    "surface_wipe",
    "place_flat",
}

CALLS = {
    "pick_place": (
        "workcell_scene.yaml",
        {"object": "ram", "grasp": "ram.top_edge", "target": "tray_spot"},
    ),
    "press_latch": (
        "workcell_scene.yaml",
        {
            "object": "ram",
            "grasp": "ram.top_edge",
            "tool": "ram.connector",
            "target": "board.dimm_slot",
            "depth_m": 0.005,
        },
    ),
    "place_flat": (
        "workcell_scene.yaml",
        {
            "object": "cpu",
            "grasp": "cpu.edges",
            "tool": "cpu.underside",
            "target": "board.cpu_socket",
        },
    ),
    "press_button": ("workcell_scene.yaml", {"target": "board.power_button"}),
    "surface_wipe": (
        "wipe_scene.yaml",
        {"tool": "sponge.pad", "target": "table.top", "region_m": [0.2, 0.1]},
    ),
}


def _task(tmp: Path, name: str, params: dict, scene: str) -> Path:
    tmp.mkdir(parents=True, exist_ok=True)
    shutil.copy(FIX / scene if not Path(scene).is_absolute() else scene, tmp / "scene.yaml")
    path = tmp / "task.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "instruction": "do it",
                "platform": "franka_panda",
                "scene": "scene.yaml",
                "template": {"name": name, "params": params},
            },
            sort_keys=False,
        )
    )
    return path


def test_required_templates_exist_with_documented_params() -> None:
    assert set(templates.available_templates()) >= REQUIRED
    for name in templates.available_templates():
        info = templates.template_info(name)
        assert info.description and info.params
        assert all(p.doc for p in info.params.values())
        # geometry and IDs only: no gains or thresholds as template parameters
        assert not any(re.search(r"gain|stiff|force_n|thresh", p) for p in info.params)


def test_peg_insertion_expansion_equals_hand_written_drill(tmp_path: Path) -> None:
    hand = compile_task(ROOT / "examples" / "drill_insertion" / "task.yaml")
    tmpl = compile_task(ROOT / "examples" / "templated_peg_insertion" / "task.yaml")
    assert tmpl.stages == hand.stages
    src = ROOT / "templates" / "peg_insertion.yaml.j2"
    assert (
        tmpl.sources["templates/peg_insertion.yaml.j2"]
        == hashlib.sha256(src.read_bytes()).hexdigest()
    )


@pytest.mark.parametrize("name", sorted(CALLS))
def test_every_template_compiles_and_lints(tmp_path: Path, name: str) -> None:
    scene, params = CALLS[name]
    path = _task(tmp_path, name, params, scene)
    plan = compile_task(path)
    assert len(plan.stages) >= 3
    rules = {f.rule for f in lint_paths([path]).findings}
    assert rules <= {"CS108"}, rules  # the workcell scene has objects other tasks use


def _err(tmp_path: Path, name: str, params: dict) -> InputError:
    path = _task(tmp_path, name, params, str(ROOT / "examples/drill_insertion/scene.yaml"))
    with pytest.raises(InputError) as ei:
        load_task(path)
    return ei.value


def test_unknown_template_lists_valid_names(tmp_path: Path) -> None:
    e = _err(tmp_path, "peg_insert", {})
    d = e.diagnostics[0]
    assert d.code == "unknown-template" and "peg_insertion" in d.choices
    assert d.location.yaml_path == "template" and d.location.line == 4


def test_missing_and_unknown_params(tmp_path: Path) -> None:
    e = _err(tmp_path, "peg_insertion", {"object": "drill_bit", "gain": 3.0})
    msgs = " | ".join(d.render() for d in e.diagnostics)
    assert "has no parameter 'gain'" in msgs
    assert "needs parameter(s) grasp, tool, target, depth_m" in msgs
    lines = (tmp_path / "task.yaml").read_text().splitlines()
    unknown, missing = e.diagnostics
    # the caret under the unknown key, not under `template:`; the missing ones at `params:`
    assert lines[unknown.location.line - 1].strip() == "gain: 3.0"
    assert unknown.location.column == lines[unknown.location.line - 1].index("gain") + 1
    assert unknown.location.yaml_path == "template.params.gain"
    assert lines[missing.location.line - 1].strip() == "params:"
    assert "insert_controller" in e.diagnostics[0].choices
    # what the missing parameters mean, not only their names
    assert "target (affordance: the bore or slot to insert into" in missing.render()


def test_param_values_checked_against_scene(tmp_path: Path) -> None:
    e = _err(
        tmp_path,
        "peg_insertion",
        {
            "object": "drill_bit",
            "grasp": "drill_bit.tip",
            "tool": "drill_bit.tip",
            "target": "fixture.bore",
            "depth_m": -0.01,
            "insert_guard": "rigid",
        },
    )
    msgs = " | ".join(d.message for d in e.diagnostics)
    assert "has no grasp 'tip'; valid: drill_bit.shank" in msgs
    lines = (tmp_path / "task.yaml").read_text().splitlines()
    grasp = next(d for d in e.diagnostics if "grasp 'tip'" in d.message)
    line = lines[grasp.location.line - 1]
    assert line.strip() == "grasp: drill_bit.tip"  # the caret under the bad value
    assert grasp.location.column == line.index("drill_bit.tip") + 1
    assert "expected a length in metres" in msgs
    assert "invalid guard_profile 'rigid'" in msgs


def _broken_templates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, body: str) -> None:
    tdir = tmp_path / "templates"
    tdir.mkdir()
    head = '{#\ndescription: test\nparams:\n  target: {type: affordance, doc: "x"}\n#}\n'
    (tdir / "broken.yaml.j2").write_text(head + body)
    monkeypatch.setattr(templates, "TEMPLATES_DIR", tdir)


def test_schema_error_in_template_reports_template_and_task_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stage = (
        "- name: s{{ i }}\n"
        "  kind: move_free\n"
        "  target: {{ target }}\n"
        "  objective: {relation: reach}\n"
        "  execution: {template: min_jerk_to, controller_profile: "
        "{{ 'free_space' if i < 2 else 'rigid' }}}\n"
        "  guards: {profile: delicate_placement}\n"
    )
    # lines 6-7 are the loop tags; the stage body starts at template line 7
    _broken_templates(tmp_path, monkeypatch, "{% for i in range(3) %}\n" + stage + "{% endfor %}\n")
    e = _err(tmp_path / "t", "broken", {"target": "fixture.bore"})
    [d] = e.diagnostics
    assert (
        d.location.file
        == "templates/broken.yaml.j2 (expanded from " + str(tmp_path / "t" / "task.yaml") + ":4:1)"
    )
    assert d.location.line == 11  # the execution line inside the loop body
    assert d.location.yaml_path == "[2].execution.controller_profile"
    assert "free_space" in d.choices


def test_yaml_syntax_error_in_template_maps_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _broken_templates(tmp_path, monkeypatch, "- name: a\n  kind: [unclosed\n")
    [d] = _err(tmp_path / "t", "broken", {"target": "fixture.bore"}).diagnostics
    assert d.code == "yaml-syntax" and d.location.line in (7, 8)
    assert "(expanded from" in d.location.file


def test_sandbox_blocks_attribute_escape(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _broken_templates(
        tmp_path, monkeypatch, "- name: {{ ''.__class__.__mro__[1].__subclasses__() }}\n"
    )
    [d] = _err(tmp_path / "t", "broken", {"target": "fixture.bore"}).diagnostics
    assert d.code == "template-render"


def test_templates_cannot_include_outside_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _broken_templates(tmp_path, monkeypatch, "{% include '../../etc/passwd' %}\n")
    [d] = _err(tmp_path / "t", "broken", {"target": "fixture.bore"}).diagnostics
    assert d.code == "template-render"


def test_press_button_expansion_equals_the_hand_written_press(tmp_path: Path) -> None:
    # the template's defaults are the ones the simulated press example runs with
    task = yaml.safe_load((ROOT / "examples" / "press_button" / "task.yaml").read_text())
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(task["scene"], sort_keys=False))
    params = {"target": "panel.button", "press_depth_m": 0.003, "approach_speed": "fast"}
    path = tmp_path / "task.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "instruction": task["instruction"],
                "platform": "franka_panda",
                "scene": "scene.yaml",
                "template": {"name": "press_button", "params": params},
            },
            sort_keys=False,
        )
    )
    hand = compile_task(ROOT / "examples" / "press_button" / "task.yaml")
    assert compile_task(path).stages == hand.stages


def test_press_depth_zero_presses_to_the_target_not_the_overshoot(tmp_path: Path) -> None:
    src = (ROOT / "examples" / "press_button" / "task.yaml").read_text()
    assert "press_depth_m: 0.003" in src
    depths = []
    for d in ("0.0", "0.003"):
        (tmp_path / "task.yaml").write_text(
            src.replace("press_depth_m: 0.003", f"press_depth_m: {d}")
        )
        press = compile_task(tmp_path / "task.yaml").stages[1].model_dump(mode="json")
        depths.append(max(p[2] for p in press["motion"]["pos"]))  # deepest point along z
    assert depths[0] == pytest.approx(0.0, abs=1e-9)
    assert depths[1] == pytest.approx(0.003, abs=1e-9)


def test_hole_suggests_the_bore_not_the_handle(tmp_path: Path) -> None:
    """A hole is a bore: the suggestion is the affordance of that type, although
    ``handle`` is spelt nearer (difflib 0.6 against 0.5)."""
    scene = yaml.safe_load((ROOT / "examples/drill_insertion/scene.yaml").read_text())
    fixture = next(o for o in scene["objects"] if o["id"] == "fixture")
    fixture["affordances"].append(
        {
            "id": "handle",
            "type": "handle",
            "pose": {"pos": [0, 0.02, 0.02], "quat_wxyz": [1, 0, 0, 0]},
        }
    )
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scene))
    params = {
        "object": "drill_bit",
        "grasp": "drill_bit.shank",
        "tool": "drill_bit.tip",
        "target": "fixture.hole",
        "depth_m": 0.02,
    }
    d = _err_in(tmp_path, params)
    assert d.suggestion == "fixture.bore", d.render_full()
    # a parameter called after what it names: `hole:` for `target:` (documented "the bore")
    params["hole"] = params.pop("target")
    params["hole"] = "fixture.bore"
    e = _errs_in(tmp_path, params)
    unknown = next(x for x in e.diagnostics if "no parameter 'hole'" in x.message)
    assert unknown.suggestion == "target"
    # a hand-written stage's target: the frame resolver suggests the same
    from costream_compiler.yaml_loader import load_yaml_text

    src = ROOT / "examples/drill_insertion/task.yaml"
    task = load_yaml_text(src.read_text(), str(src)).data  # YAML 1.2: `on` stays a key
    task["scene"] = "s.yaml"
    next(s for s in task["stages"] if s["name"] == "insert")["target"] = "fixture.hole"
    (tmp_path / "hand.yaml").write_text(yaml.safe_dump(task, sort_keys=False))
    with pytest.raises(InputError) as ei:
        load_task(tmp_path / "hand.yaml")
    assert ei.value.diagnostics[0].suggestion == "bore"


def _errs_in(tmp_path: Path, params: dict) -> InputError:
    path = tmp_path / "task.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "instruction": "do it",
                "platform": "franka_panda",
                "scene": "s.yaml",
                "template": {"name": "peg_insertion", "params": params},
            },
            sort_keys=False,
        )
    )
    with pytest.raises(InputError) as ei:
        load_task(path)
    return ei.value


def _err_in(tmp_path: Path, params: dict):  # type: ignore[no-untyped-def]
    [d] = _errs_in(tmp_path, params).diagnostics
    return d
