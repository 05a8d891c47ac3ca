"""Frozen plans: determinism, content, and the verifier's refusals."""

import json
import shutil

import pytest
from typer.testing import CliRunner

from costream_compiler import profiles
from costream_compiler.cli import app
from costream_compiler.compiler import compile_task
from costream_compiler.plan import load_verified_plan, write_plan
from costream_plan.errors import PlanError
from costream_plan.io import canonical_json, plan_hash
from costream_plan.se3 import SE3
from tests.conftest import EXAMPLES

runner = CliRunner()


@pytest.mark.parametrize("example", ["drill_insertion", "gpu_insertion"])
def test_compile_twice_byte_identical(tmp_path, example):
    task = EXAMPLES / example / "task.yaml"
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for out in (a, b):
        r = runner.invoke(app, ["compile", str(task), "-o", str(out)])
        assert r.exit_code == 0, r.output
    assert a.read_bytes() == b.read_bytes()
    plan = json.loads(a.read_text())
    assert plan["plan_sha256"] == plan_hash(plan)


def test_plan_contents(drill_dir):
    plan = compile_task(drill_dir / "task.yaml").model_dump(mode="json")
    assert plan["schema_version"] == "costream.plan/2"
    assert plan["platform"]["id"] == "franka_panda"
    assert plan["platform"]["calibration_sha256"] == profiles.calibration_sha256("franka_panda")
    assert set(plan["sources"]) >= {
        "task.yaml",
        "scene.yaml",
        "profiles/platforms/franka_panda.yaml",
    }
    text = canonical_json(plan)
    assert "drill_insertion" not in text and str(drill_dir) not in text  # no paths back
    names = [s["name"] for s in plan["stages"]]
    assert names == ["pre_grasp", "grasp", "lift", "approach", "insert", "release", "retreat"]
    ins = plan["stages"][4]
    # numbers come from the calibration through the profile IDs
    cal = profiles.load_calibration("franka_panda")
    assert ins["controller"]["stiffness"][0] == cal.stiffness["translation_npm"]["medium"]
    assert ins["controller"]["stiffness"][3] == cal.stiffness["rotation_nmprad"]["medium"]
    assert ins["controller"]["compliant_axes"] == [True, True, False, True, True, False]
    assert ins["composition"]["owned"]["force"] == ["x", "y", "rx", "ry"]
    assert ins["bounds"]["force_n"] == cal.force_limit_n["medium"]
    m = cal.effective_inertia["translation_kg"]
    assert ins["controller"]["damping"][2] == pytest.approx(2 * (1000.0 * m) ** 0.5)
    # anchor of the insertion = the bore frame in the world
    T_bore = SE3.from_pos_quat([0.5, 0.15, 0.05], [0, 1, 0, 0])
    assert SE3.from_dict(ins["anchor"]).allclose(T_bore, atol=1e-9)
    # stage chaining: each stage starts where the previous one ended
    for prev, nxt in zip(plan["stages"], plan["stages"][1:], strict=False):
        assert SE3.from_dict(prev["goal_tcp_W"]).allclose(SE3.from_dict(nxt["start_tcp_W"]))
    # the approach's grounding was solved, its residual report is in the plan
    g = plan["stages"][3]["grounding"]
    assert g["method"] in ("cold", "warm") and g["converged"]
    assert {t["name"] for t in g["terms"]} >= {"point_align", "axis_align"}


def _reseal(d: dict) -> dict:
    d = dict(d)
    d["plan_sha256"] = plan_hash(d)
    return d


def _write(path, d: dict):
    path.write_text(canonical_json(d) + "\n", encoding="utf-8")
    return path


def test_verifier_refuses_tampering(drill_dir, tmp_path):
    plan = compile_task(drill_dir / "task.yaml")
    write_plan(plan, tmp_path / "ok.json")
    load_verified_plan(tmp_path / "ok.json")
    bad = plan.model_dump(mode="json")
    bad["stages"][4]["bounds"]["force_n"] = 500.0
    with pytest.raises(PlanError) as e:
        load_verified_plan(_write(tmp_path / "bad.json", bad))
    assert e.value.reason == "tampered" and "modified" in str(e.value)


def test_verifier_refuses_unknown_schema_version(drill_dir, tmp_path):
    plan = compile_task(drill_dir / "task.yaml").model_dump(mode="json")
    plan["schema_version"] = "costream.plan/99"
    with pytest.raises(PlanError) as e:
        load_verified_plan(_write(tmp_path / "p.json", _reseal(plan)))
    assert e.value.reason == "schema-version" and "costream.plan/99" in str(e.value)


def test_verifier_refuses_other_platform(drill_dir, tmp_path):
    plan = compile_task(drill_dir / "task.yaml").model_dump(mode="json")
    plan["platform"]["id"] = "ur5e"
    with pytest.raises(PlanError) as e:
        load_verified_plan(_write(tmp_path / "p.json", _reseal(plan)))
    assert e.value.reason == "platform" and "ur5e" in str(e.value)


def test_verifier_refuses_other_calibration(drill_dir, tmp_path, monkeypatch):
    plan = compile_task(drill_dir / "task.yaml")
    write_plan(plan, tmp_path / "p.json")
    prof = tmp_path / "profiles"
    shutil.copytree(profiles.PROFILES_DIR, prof)
    cal = prof / "platforms" / "franka_panda.yaml"
    cal.write_text(cal.read_text().replace("safety_margin: 0.8", "safety_margin: 0.9"))
    monkeypatch.setattr(profiles, "PROFILES_DIR", prof)
    monkeypatch.setattr(profiles, "PLATFORMS_DIR", prof / "platforms")
    with pytest.raises(PlanError) as e:
        load_verified_plan(tmp_path / "p.json")
    assert e.value.reason == "calibration"


def test_verify_command(drill_dir):
    out = drill_dir / "plan.json"
    assert (
        runner.invoke(app, ["compile", str(drill_dir / "task.yaml"), "-o", str(out)]).exit_code == 0
    )
    r = runner.invoke(app, ["verify", str(out)])
    assert r.exit_code == 0 and "ok" in r.output
    out.write_text(out.read_text().replace('"force_n":25.0', '"force_n":250.0', 1))
    r = runner.invoke(app, ["verify", str(out)])
    assert r.exit_code == 2 and "hash mismatch" in r.output


def test_explain_and_profiles_commands(drill_dir):
    out = drill_dir / "plan.json"
    runner.invoke(app, ["compile", str(drill_dir / "task.yaml"), "-o", str(out)])
    r = runner.invoke(app, ["explain", str(out)])
    assert r.exit_code == 0
    assert "[4] insert" in r.output and "compliant_insertion (admittance)" in r.output
    r = runner.invoke(app, ["explain", str(out), "--json"])
    assert json.loads(r.output)[4]["motion"]["duration_s"] > 0
    r = runner.invoke(app, ["profiles", "--json"])
    data = json.loads(r.output)
    assert set(data["controller_profiles"]) == {
        "free_space",
        "guarded_approach",
        "compliant_insertion",
        "high_force_press",
        "force_press",
        "surface_wiping",
        "search_press",
    }
    assert set(data["guard_profiles"]) == {
        "delicate_placement",
        "rigid_insertion",
        "high_force_locking",
        "surface_wiping",
    }
    r = runner.invoke(app, ["profiles"])
    assert r.exit_code == 0 and "rigid_insertion" in r.output
