"""`costream lint`: every rule with a failing and a passing fixture, formats, exit codes.

Fixtures are the drill insertion example with one change each (written to a temp folder
beside a copy of its scene), plus files under ``fixtures/lint/``.
"""

from __future__ import annotations

import copy
import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.lint.output import explain_rule, render
from costream_compiler.lint.rules import RULES
from costream_compiler.lint.runner import lint_paths
from costream_compiler.yaml_loader import load_yaml_text

ROOT = Path(__file__).resolve().parents[2]
DRILL = ROOT / "examples" / "drill_insertion"
FIXTURES = Path(__file__).parent / "fixtures" / "lint"
runner = CliRunner()


def _load(path: Path) -> dict[str, Any]:
    """Read YAML the way the compiler does (YAML 1.2: ``on`` stays a string)."""
    return load_yaml_text(path.read_text(), str(path)).data


def _drill() -> dict[str, Any]:
    return _load(DRILL / "task.yaml")


def _write(tmp: Path, task: dict[str, Any], scene: dict[str, Any] | None = None) -> Path:
    tmp.mkdir(parents=True, exist_ok=True)
    if scene is None:
        shutil.copy(DRILL / "scene.yaml", tmp / "scene.yaml")
    else:
        (tmp / "scene.yaml").write_text(yaml.safe_dump(scene))
    path = tmp / "task.yaml"
    path.write_text(yaml.safe_dump(task, sort_keys=False))
    return path


def _stage(task: dict[str, Any], name: str) -> dict[str, Any]:
    return next(s for s in task["stages"] if s["name"] == name)


def _rules(path: Path, compile: bool = True) -> list[str]:
    return sorted({f.rule for f in lint_paths([path], compile=compile).findings})


# --- one (failing mutation, passing mutation) pair per rule ---------------------------


def _unknown_frame(t: dict, fail: bool) -> None:
    _stage(t, "insert")["target"] = "fixture.nope" if fail else "fixture.bore"


def _tool_not_held(t: dict, fail: bool) -> None:
    # the lift carries the bit; a tool frame on the bit before the grasp is unreachable
    _stage(t, "pre_grasp")["frames"]["tool"] = "drill_bit.tip" if fail else "tcp"


def _objects_overlap(t: dict, fail: bool, scene: dict) -> None:
    scene["objects"][1]["pose"]["pos"] = [0.53, 0.15, 0.015] if fail else [0.45, -0.15, 0.015]


def _out_of_reach(t: dict, fail: bool, scene: dict) -> None:
    scene["objects"][0]["pose"]["pos"] = [1.6, 0.15, 0.025] if fail else [0.6, 0.15, 0.025]


def _contradiction(t: dict, fail: bool) -> None:
    st = _stage(t, "insert")
    st["guards"]["profile"] = "surface_wiping" if fail else "high_force_locking"


def _press_under_delicate(t: dict, fail: bool) -> None:
    st = _stage(t, "insert")
    st["execution"]["controller_profile"] = "force_press"
    st["guards"]["profile"] = "delicate_placement" if fail else "high_force_locking"
    st["composition"]["ownership"] = {"motion": ["all"], "force": ["progress"]}
    st["composition"]["residual_bounds"] = "none"


def _unreachable_force(t: dict, fail: bool) -> None:
    # high_force_press: 18 N along z at 2000 N/m; under a 5 mm error clip (the fixture
    # small_error_clip) at most 10 N; force_press's 10 N stays within it
    _press_under_delicate(t, False)
    _stage(t, "insert")["execution"]["controller_profile"] = (
        "high_force_press" if fail else "force_press"
    )


def _unowned(t: dict, fail: bool) -> None:
    own = _stage(t, "insert")["composition"]["ownership"]
    own["motion"] = ["z", "rz"]
    own["residual"] = ["lateral"] if fail else ["lateral", "roll", "pitch"]
    own["force"] = ["lateral"] if fail else ["lateral", "roll", "pitch"]


def _residual_stiff(t: dict, fail: bool) -> None:
    own = _stage(t, "insert")["composition"]["ownership"]
    own["residual"] = ["lateral", "progress"] if fail else ["lateral"]


def _no_force_guard(t: dict, fail: bool) -> None:
    st = _stage(t, "grasp")
    st["guards"]["failure"] = ["timeout"] if fail else ["excess_torque", "timeout"]
    st["recovery"] = [{"on": "timeout", "action": "safe_stop"}]


def _no_recovery(t: dict, fail: bool) -> None:
    st = _stage(t, "approach")
    st["recovery"] = [] if fail else [{"on": "excess_force", "action": "safe_stop"}]


def _residual_limit(t: dict, fail: bool) -> None:
    # `loose` exceeds the limit of the shrunk calibration (see the autouse fixture)
    _stage(t, "insert")["composition"]["residual_bounds"] = "loose" if fail else "tight"


@pytest.fixture
def small_error_clip(monkeypatch: pytest.MonkeyPatch) -> None:
    """The real Panda calibration with the impedance's error clip cut to 5 mm (so that
    the high force target, 18 N, is beyond what its stiff axis can exert: CS111)."""
    from costream_compiler import profiles

    real = profiles.load_calibration("franka_panda")
    clip = profiles.TransRot(translation_m=0.005, rotation_rad=real.error_clip.rotation_rad)
    small = real.model_copy(update={"error_clip": clip})
    orig = profiles.load_calibration

    def load(platform: str) -> profiles.Calibration:
        return small if platform == "franka_panda" else orig(platform)

    monkeypatch.setattr(profiles, "load_calibration", load)


@pytest.fixture
def small_residual_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The real Panda calibration with residual_limit cut to 3 mm / 0.05 rad.

    The compiler refuses a calibration file whose levels exceed its limit, so the only
    way to see CS106 fire is a calibration changed after loading (``model_copy`` skips
    validation); `tight` (2 mm, 0.035 rad) stays within it, `medium`/`loose` do not.
    """
    from costream_compiler import profiles

    real = profiles.load_calibration("franka_panda")
    small = real.model_copy(
        update={"residual_limit": profiles.TransRot(translation_m=0.003, rotation_rad=0.05)}
    )
    orig = profiles.load_calibration

    def load(platform: str) -> profiles.Calibration:
        return small if platform == "franka_panda" else orig(platform)

    monkeypatch.setattr(profiles, "load_calibration", load)


def _release_first(t: dict, fail: bool) -> None:
    rel = _stage(t, "release")
    if fail:
        t["stages"].insert(0, copy.deepcopy(rel) | {"name": "early_release"})


def _double_grasp(t: dict, fail: bool) -> None:
    g = _stage(t, "grasp")
    if fail:
        t["stages"].insert(2, copy.deepcopy(g) | {"name": "grasp_again"})


def _unused(t: dict, fail: bool, scene: dict) -> None:
    scene["predicates"] = [p for p in scene["predicates"] if p["args"][-1] != "bit_holder"]
    if not fail:
        scene["predicates"].append({"relation": "clear", "args": ["bit_holder"]})


def _unwatched(t: dict, fail: bool) -> None:
    st = _stage(t, "lift")
    st["recovery"].append({"on": "slip" if fail else "timeout", "action": "safe_stop"})


def _bounds_mismatch(t: dict, fail: bool) -> None:
    _stage(t, "insert")["composition"]["residual_bounds"] = "none" if fail else "medium"


def _untrackable(t: dict, fail: bool, scene: dict) -> None:
    # The bit becomes a 40 mm square bar: a smooth face covers the gel window; a knurled
    # one can be tracked.
    bit = next(o for o in scene["objects"] if o["id"] == "drill_bit")
    bit["geometry"] = {"type": "box", "size": [0.04, 0.04, 0.07]}
    bit["pose"]["pos"][2] = 0.065  # on the holder: a 40 mm bar does not fit its 9.5 mm bore
    bit["surface"] = (
        {"relief": "smooth"} if fail else {"relief": "knurl", "amplitude_mm": 0.15, "period_mm": 1}
    )


def _fine_relief(t: dict, fail: bool, scene: dict) -> None:
    bit = next(o for o in scene["objects"] if o["id"] == "drill_bit")
    bit["surface"]["period_mm"] = 0.2 if fail else 45


def _wide_peg(t: dict, fail: bool, scene: dict) -> None:
    # a 12 mm bit for the 8.5 mm bore: the compiler's peg check (CS115); 8 mm fits
    bit = next(o for o in scene["objects"] if o["id"] == "drill_bit")
    bit["geometry"]["radius"] = 0.006 if fail else 0.004
    holder = next(o for o in scene["objects"] if o["id"] == "bit_holder")
    holder["affordances"][0]["diameter"] = 0.013  # the holder takes the 12 mm bit (CS114)


def _tip_up(t: dict, fail: bool, scene: dict) -> None:
    # the tip frame's z pointing up, against the insertion: the arm would have to turn the
    # bit over to put it into the bore (the compiler's reach check, CS116)
    bit = next(o for o in scene["objects"] if o["id"] == "drill_bit")
    tip = next(a for a in bit["affordances"] if a["id"] == "tip")
    tip["pose"]["quat_wxyz"] = [1, 0, 0, 0] if fail else [0, 1, 0, 0]


def _far_target(t: dict, fail: bool, scene: dict) -> None:
    # the fixture 0.9 m out: within the arm's stretched length (no CS101), beyond what its
    # joints reach with the bit upright (the compiler's IK, CS116)
    fixture = next(o for o in scene["objects"] if o["id"] == "fixture")
    fixture["pose"]["pos"][0] = 0.9 if fail else 0.5


def _force_unowned(t: dict, fail: bool) -> None:
    _press_under_delicate(t, False)
    own = _stage(t, "insert")["composition"]["ownership"]
    own["force"] = [] if fail else ["progress"]


def _limit_below_press(t: dict, fail: bool) -> None:
    # the release starts tared at the press's 10 N: delicate_placement trips at 10 N
    _press_under_delicate(t, False)
    rel = _stage(t, "release")
    rel["guards"]["failure"] = ["excess_force", "timeout"]
    rel["guards"]["profile"] = "delicate_placement" if fail else "rigid_insertion"


COMPILE_RULES = {"CS115", "CS116"}
CASES: list[tuple[str, str, Callable[..., None], bool]] = [
    ("CS101", "unknown", _unknown_frame, False),
    ("CS101", "tool-not-held", _tool_not_held, False),
    ("CS101", "out-of-reach", _out_of_reach, True),
    ("CS102", "wipe-guard", _contradiction, False),
    ("CS102", "press-delicate", _press_under_delicate, False),
    ("CS103", "unowned", _unowned, False),
    ("CS104", "stiff", _residual_stiff, False),
    ("CS105", "no-force-guard", _no_force_guard, False),
    ("CS105", "no-recovery", _no_recovery, False),
    ("CS106", "limit", _residual_limit, False),
    ("CS107", "release-first", _release_first, False),
    ("CS107", "double-grasp", _double_grasp, False),
    ("CS108", "unused", _unused, True),
    ("CS109", "unwatched", _unwatched, False),
    ("CS110", "mismatch", _bounds_mismatch, False),
    ("CS111", "unreachable-force", _unreachable_force, False),
    ("CS112", "untrackable-surface", _untrackable, True),
    ("CS113", "fine-relief", _fine_relief, True),
    ("CS114", "overlap", _objects_overlap, True),
    ("CS115", "wide-peg", _wide_peg, True),
    ("CS116", "far-target", _far_target, True),
    ("CS117", "force-unowned", _force_unowned, False),
    ("CS118", "limit-below-press", _limit_below_press, False),
    ("CS119", "tip-up", _tip_up, True),
]


@pytest.mark.parametrize(
    ("rule", "label", "mutate", "needs_scene"), CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES]
)
def test_rule_fails_and_passes(
    request: pytest.FixtureRequest,
    tmp_path: Path,
    rule: str,
    label: str,
    mutate: Callable[..., None],
    needs_scene: bool,
) -> None:
    if rule == "CS106":
        request.getfixturevalue("small_residual_limit")
    if rule == "CS111":
        request.getfixturevalue("small_error_clip")
    for fail in (True, False):
        task = _drill()
        scene = _load(DRILL / "scene.yaml")
        if needs_scene:
            mutate(task, fail, scene)
        else:
            mutate(task, fail)
        path = _write(tmp_path / ("fail" if fail else "pass"), task, scene)
        # the compile (CS115/CS116) refuses some other rules' fixtures too (a bore the
        # 40 mm bar cannot enter): those rules are checked without it
        found = _rules(path, compile=rule in COMPILE_RULES)
        if fail:
            assert found == [rule], (label, found)
        else:
            assert found == [], (label, found)


def test_every_rule_is_tested_and_explained() -> None:
    tested = {c[0] for c in CASES} | {"CS000", "CS100"}
    assert tested == set(RULES)
    for rid in RULES:
        text = explain_rule(rid)
        assert text.startswith(rid) and len(text) > 120


def test_shipped_examples_lint_clean() -> None:
    res = lint_paths([ROOT / "examples"])
    assert len(res.files) >= 3
    assert res.findings == [] and res.exit_code == 0


def test_schema_error_is_cs100_located(tmp_path: Path) -> None:
    task = _drill()
    _stage(task, "insert")["guards"]["profile"] = "rigid"
    path = _write(tmp_path, task)
    res = lint_paths([path])
    assert [f.rule for f in res.findings] == ["CS100"]
    f = res.findings[0]
    assert f.path.endswith("guards.profile") and f.line is not None
    assert "rigid_insertion" in f.message
    assert res.exit_code == 1


@pytest.mark.parametrize("name", ["syntax.task.yaml", "binary.task.yaml", "missing.task.yaml"])
def test_unreadable_input_exits_2(name: str) -> None:
    path = FIXTURES / name
    r = runner.invoke(app, ["lint", str(path)])
    assert r.exit_code == 2, r.output
    assert "CS000" in r.output


@pytest.mark.usefixtures("small_residual_limit")
def test_file_level_suppression(tmp_path: Path) -> None:
    task = _drill()
    _residual_limit(task, True)
    task["lint"] = {"ignore": ["CS106"]}
    assert _rules(_write(tmp_path, task)) == []


def test_inline_suppression_on_stage_line(tmp_path: Path) -> None:
    task = _drill()
    _residual_stiff(task, True)
    path = _write(tmp_path, task)
    text = path.read_text().replace("- name: insert\n", "- name: insert  # lint: ignore[CS104]\n")
    path.write_text(text)
    assert _rules(path) == []
    path.write_text(text.replace("ignore[CS104]", "ignore[CS105]"))
    assert _rules(path) == ["CS104"]


@pytest.mark.usefixtures("small_residual_limit")
def test_cli_ignore_and_select(tmp_path: Path) -> None:
    task = _drill()
    _residual_limit(task, True)
    _unwatched(task, True)
    path = _write(tmp_path, task)
    assert _rules(path) == ["CS106", "CS109"]
    r = runner.invoke(app, ["lint", str(path), "--ignore", "CS106", "--format", "json"])
    assert r.exit_code == 1
    assert [f["rule"] for f in json.loads(r.output)["findings"]] == ["CS109"]
    r = runner.invoke(
        app, ["lint", str(path), "--select", "CS106,CS109", "--ignore", "CS109,CS106"]
    )
    assert r.exit_code == 0, r.output


GITHUB = re.compile(r"^::(error|warning) file=[^,:\n]+,line=\d+,col=\d+,title=CS\d{3}::[^\r\n]+$")


def test_github_format_is_workflow_command_syntax(tmp_path: Path) -> None:
    task = _drill()
    _residual_stiff(task, True)
    _release_first(task, True)
    path = _write(tmp_path, task)
    r = runner.invoke(app, ["lint", str(path), "--format", "github"])
    assert r.exit_code == 1
    lines = r.output.strip().splitlines()
    assert len(lines) == 2
    for ln in lines:
        assert GITHUB.match(ln), ln
    assert any("title=CS104" in ln for ln in lines)


def test_github_format_escapes() -> None:
    from costream_compiler.lint.rules import Finding
    from costream_compiler.lint.runner import LintResult

    res = LintResult([Finding("CS100", "error", "a: b,\nc 100%", "x,y:z.yaml", 3, 4)], ["f"])
    assert render(res, "github") == (
        "::error file=x%2Cy%3Az.yaml,line=3,col=4,title=CS100::a: b,%0Ac 100%25"
    )


def test_text_and_json_formats(tmp_path: Path) -> None:
    task = _drill()
    _no_recovery(task, True)
    path = _write(tmp_path, task)
    r = runner.invoke(app, ["lint", str(path)])
    assert r.exit_code == 1
    assert re.search(r"task\.yaml:\d+:\d+: CS105 \[error\]", r.output)
    r = runner.invoke(app, ["lint", str(path), "--format", "json"])
    data = json.loads(r.output)
    assert data["ok"] is False and data["findings"][0]["rule"] == "CS105"
    r = runner.invoke(app, ["lint", str(ROOT / "examples")])
    assert r.exit_code == 0 and "All checks passed" in r.output


def test_folder_discovery(tmp_path: Path) -> None:
    good = _write(tmp_path / "a", _drill())
    bad_task = _drill()
    _no_recovery(bad_task, True)
    bad = _write(tmp_path / "b", bad_task)
    bad.rename(tmp_path / "b" / "other.task.yaml")
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "notes.yaml").write_text("not: a task\n")
    res = lint_paths([tmp_path])
    assert sorted(Path(f).name for f in res.files) == ["other.task.yaml", "task.yaml"]
    assert {Path(f.file).name for f in res.findings} == {"other.task.yaml"}
    assert [Path(f).name for f, _ in res.skipped] == ["notes.yaml"]  # the scenes: used
    assert good.exists()


def test_folder_checks_every_yaml_task_whatever_its_name(tmp_path: Path) -> None:
    # a task named peg.yaml with a 12 mm bit for the 8.5 mm bore: checked, not skipped
    task, scene = _drill(), _load(DRILL / "scene.yaml")
    _wide_peg(task, True, scene)
    _write(tmp_path, task, scene).rename(tmp_path / "peg.yaml")
    (tmp_path / "notes.yml").write_text("- a list, not a task\n")
    (tmp_path / "spare_scene.yaml").write_text(yaml.safe_dump(scene))
    r = runner.invoke(app, ["lint", str(tmp_path)])
    assert r.exit_code == 1, r.output
    assert "peg.yaml:" in r.output and "CS115" in r.output
    assert "skipped " + str(tmp_path / "notes.yml") in r.output
    assert "skipped " + str(tmp_path / "spare_scene.yaml") + ": a scene file" in r.output
    assert "scene.yaml: " not in r.output.replace("spare_scene.yaml: ", "")  # used: not skipped
    assert "2 YAML files skipped" in r.output


def test_schema_error_does_not_hide_other_stages(tmp_path: Path) -> None:
    task = _drill()
    _stage(task, "insert")["execution"]["controller_profile"] = "compliant_insertoin"
    _no_recovery(task, True)  # the approach, an earlier stage that parsed
    _unwatched(task, True)  # the lift
    path = _write(tmp_path, task)
    res = lint_paths([path])
    got = sorted((f.rule, f.path.split(".")[0]) for f in res.findings)
    assert got == [("CS100", "stages[4]"), ("CS105", "stages[3]"), ("CS109", "stages[2]")], got
    assert res.partial == [str(path)]
    bad = next(f for f in res.findings if f.rule == "CS100")
    assert bad.suggestion == "compliant_insertion"
    # a stage after the dropped one keeps its own index and line
    _stage(task, "insert")["execution"]["controller_profile"] = "compliant_insertion"
    _stage(task, "pre_grasp")["guards"]["profile"] = "rigid"
    res = lint_paths([_write(tmp_path / "2", task)])
    got = sorted((f.rule, f.path.split(".")[0]) for f in res.findings)
    assert got == [("CS100", "stages[0]"), ("CS105", "stages[3]"), ("CS109", "stages[2]")], got
    text = (tmp_path / "2" / "task.yaml").read_text().splitlines()
    cs105 = next(f for f in res.findings if f.rule == "CS105")
    assert "recovery" in text[cs105.line - 1] or "approach" in text[cs105.line - 1]


def test_select_reports_only_the_selected_rule(tmp_path: Path) -> None:
    task, scene = _drill(), _load(DRILL / "scene.yaml")
    _unused(task, True, scene)
    _no_recovery(task, True)
    _write(tmp_path / "a", task, scene)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "task.yaml").write_bytes(b"\x00\x01 binary")
    r = runner.invoke(app, ["lint", str(tmp_path), "--select", "CS108", "--format", "concise"])
    assert r.exit_code == 2, r.output  # an unreadable file still says so in the exit code
    rules = set(re.findall(r": (CS\d{3}) \[", r.output))
    assert rules == {"CS108"}, r.output
    assert "unreadable (CS000, not selected)" in r.output


@pytest.mark.parametrize(
    ("given", "hint"), [("CS999", None), ("CS1O4", "CS104"), ("cs104", None), ("CS10A", None)]
)
def test_rule_id_did_you_mean_only_close(given: str, hint: str | None) -> None:
    r = runner.invoke(app, ["lint", "--explain", given])
    if given == "cs104":  # IDs are not case-sensitive
        assert r.exit_code == 0
        return
    assert r.exit_code == 2
    if hint is None:
        assert "did you mean" not in r.output, r.output
    else:
        assert f"did you mean '{hint}'?" in r.output, r.output


def test_precommit_hook_lists_the_rule_range() -> None:
    hooks = yaml.safe_load((ROOT / ".pre-commit-hooks.yaml").read_text())
    desc = hooks[0]["description"]
    ids = sorted(RULES)
    assert f"{ids[0]}-{ids[-1]}" in desc, desc


def test_lint_clean_means_compiles(tmp_path: Path) -> None:
    """Lint, then compile, the broken variants: lint refuses what compile refuses; the
    passing variants compile (the shipped examples: test_shipped_examples_lint_clean)."""
    from costream_compiler.compiler import compile_task
    from costream_compiler.errors import InputError

    for label, mutate in (("wide", _wide_peg), ("far", _far_target), ("tip-up", _tip_up)):
        for fail in (True, False):
            task, scene = _drill(), _load(DRILL / "scene.yaml")
            mutate(task, fail, scene)
            path = _write(tmp_path / f"{label}-{fail}", task, scene)
            clean = lint_paths([path]).exit_code == 0
            try:
                compile_task(path)
                compiles = True
            except InputError:
                compiles = False
            assert clean == compiles == (not fail), (label, fail, clean, compiles)


def test_explain_cli() -> None:
    r = runner.invoke(app, ["lint", "--explain", "CS104"])
    assert r.exit_code == 0 and "stiff" in r.output
    r = runner.invoke(app, ["lint", "--explain", "CS999"])
    assert r.exit_code == 2


def test_templated_finding_points_at_the_param_that_wrote_it(tmp_path: Path) -> None:
    src = ROOT / "examples" / "templated_peg_insertion"
    task = _load(src / "task.yaml")
    task["template"]["params"]["insert_guard"] = "surface_wiping"
    path = _write(tmp_path, task)
    res = lint_paths([path])
    assert {f.rule for f in res.findings} == {"CS102"}
    f = res.findings[0]
    lines = path.read_text().splitlines()
    assert f.file == str(path) and lines[f.line - 1].strip() == "insert_guard: surface_wiping"
    assert re.fullmatch(
        r"template\.params\.insert_guard \(stages\[3\]\.guards\.profile in "
        r"templates/peg_insertion\.yaml\.j2:\d+\)",
        f.path,
    ), f.path


def test_templated_compile_error_names_the_users_file_and_param(tmp_path: Path) -> None:
    src = ROOT / "examples" / "templated_peg_insertion"
    scene = _load(src / "scene.yaml")
    _tip_up({}, True, scene)  # the tip frame pointing up: unreachable insertion
    path = _write(tmp_path, _load(src / "task.yaml"), scene)
    res = lint_paths([path])
    # the compiler's refusal, and the rule that says why (the tip frame's z points up)
    assert {f.rule for f in res.findings} == {"CS116", "CS119"}
    f = next(f for f in res.findings if f.rule == "CS116")
    assert f.file == str(path)
    assert f.path.startswith("template.params.target (stages[3].target in templates/")
    assert path.read_text().splitlines()[f.line - 1].strip() == "target: fixture.bore"
    why = next(f for f in res.findings if f.rule == "CS119")
    assert why.path.startswith("template.params.tool (stages[3].frames.tool in templates/")
    assert path.read_text().splitlines()[why.line - 1].strip() == "tool: drill_bit.tip"
    r = runner.invoke(app, ["compile", str(path), "-o", str(tmp_path / "p.json")])
    assert r.exit_code == 2
    assert f"{path}:{f.line}:" in r.output and "template.params.target" in r.output
