"""The trust check on a plan's content (runtime/plan_content.py, runtime/scene_checks.py):
resealed plans inside the safety envelope that would move the hand into a fixture or below
the table, drop a required guard, open the hand under a held part, carry a tool offset off
the part or a scene the world builder cannot make are refused by `verify` and `run` with
exit 2 and a located message, before any motion. Every example plan still verifies."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_plan.io import plan_hash
from costream_runtime import scene_checks
from costream_runtime.plan_content import content_problems
from tests.conftest import EXAMPLES
from tests.plan_builders import plan_dict, to_plan

runner = CliRunner()
Edit = Callable[[dict[str, Any]], None]


def _stage(d: dict[str, Any], name: str) -> dict[str, Any]:
    return next(s for s in d["stages"] if s["name"] == name)


def _obj(d: dict[str, Any], oid: str) -> dict[str, Any]:
    return next(o for o in d["scene"]["objects"] if o["id"] == oid)


def _write(tmp_path: Path, d: dict[str, Any]) -> Path:
    f = tmp_path / "plan.json"
    f.write_text(json.dumps(d | {"plan_sha256": plan_hash(d)}), encoding="utf-8")
    return f


def _move_anchor(stage: str, dz: float = 0.0, dx: float = 0.0) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        a = _stage(d, stage)["anchor"]["pos"]
        a[0] += dx
        a[2] += dz

    return edit


def _drop_guard(stage: str, guard: str = "excess_force") -> Edit:
    def edit(d: dict[str, Any]) -> None:
        s = _stage(d, stage)
        s["guards"]["failure"] = [g for g in s["guards"]["failure"] if g["type"] != guard]
        s["recovery"] = [r for r in s["recovery"] if r["on"] != guard]

    return edit


def _both(*edits: Edit) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        for e in edits:
            e(d)

    return edit


def _tcp_offset(stage: str, dz: float) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        _stage(d, stage)["T_tool_tcp"]["pos"][2] += dz

    return edit


def _open_during_lift(d: dict[str, Any]) -> None:
    _stage(d, "lift")["gripper"] = {"command": "open", "width_m": 0.08, "force_n": 20.0}


def _open_before_insert(d: dict[str, Any]) -> None:
    # the approach opens the hand (and claims to hold nothing); the insert still holds
    _stage(d, "approach")["gripper"] = {"command": "open", "width_m": 0.08, "force_n": 20.0}
    _stage(d, "approach")["held_object"] = None


def _rename_kind(stage: str, kind: str, relation: str) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        s = _stage(d, stage)
        s["kind"], s["relation"] = kind, relation

    return edit


def _geometry(oid: str, **fields: Any) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        g = _obj(d, oid)["geometry"]
        g.clear()
        g.update(fields)

    return edit


def _affordance(oid: str, key: str, value: Any) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        _obj(d, oid)["affordances"][0][key] = value

    return edit


# (edit, a phrase of the refusal)
CASES: dict[str, tuple[Edit, str]] = {
    "approach 5 cm into the fixture, guard removed": (
        _both(_move_anchor("approach", dz=-0.05), _drop_guard("approach")),
        "into the solid of fixed object 'fixture'",
    ),
    "approach guard removed": (_drop_guard("approach"), "needs an 'excess_force' guard"),
    "approach renamed move_free, guard removed": (
        _both(
            _rename_kind("approach", "move_free", "reach"),
            _drop_guard("approach"),
            _move_anchor("approach", dz=-0.05),
        ),
        "into the solid",  # renamed, it is still not allowed into the fixture
    ),
    "grasp 15 cm below the table": (_move_anchor("grasp", dz=-0.15), "below the table top"),
    "insertion 2 cm beside the bore": (
        _move_anchor("insert", dx=0.02),
        "into the solid of fixed object 'fixture'",
    ),
    "8 cm TCP correction": (_tcp_offset("insert", -0.08), "outside the extent of the held part"),
    "hand opens during the lift": (_open_during_lift, "opens the hand while the stage holds"),
    "hand opened, part still held later": (_open_before_insert, "no stage has closed it since"),
    "unknown stage kind": (_rename_kind("lift", "teleport", "lift"), "valid choices"),
    "insert anchor 5 mm off its grounding": (
        _move_anchor("insert", dx=0.005),
        "from where its grounding term problem[0] (frame_align on fixture) puts it",
    ),
    "lift anchor moved: the hand would jump": (
        _move_anchor("lift", dz=0.05),
        "starts 50.0 mm from where stages[1] ends",
    ),
    "geometry teapot": (_geometry("fixture", type="teapot"), "not a geometry the world builder"),
    "size 1e9": (_geometry("fixture", type="box", size=[1e9, 0.1, 0.05]), "is outside"),
    "diameter 'wide'": (_affordance("fixture", "diameter", "wide"), "expected a finite number"),
    "mesh naming /etc/passwd": (
        _geometry("drill_bit", type="mesh", path="/etc/passwd"),
        "opens no file a plan names",
    ),
    "mesh of 20 m": (
        _geometry(
            "drill_bit",
            type="mesh",
            scale=1000.0,
            vertices=[[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.02]],
        ),
        "the scaled mesh spans 40 m",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_resealed_content_edit_is_refused_by_verify(tmp_path: Path, case: str) -> None:
    edit, phrase = CASES[case]
    d = plan_dict("drill_insertion")
    edit(d)
    r = runner.invoke(app, ["verify", str(_write(tmp_path, d))])
    assert r.exit_code == 2, r.output
    assert phrase in r.output, r.output
    assert "Traceback" not in r.output


def test_run_refuses_before_any_motion(tmp_path: Path) -> None:
    d = plan_dict("drill_insertion")
    _both(_move_anchor("approach", dz=-0.05), _drop_guard("approach"))(d)
    out = tmp_path / "run"
    r = runner.invoke(app, ["run", str(_write(tmp_path, d)), "--sim", "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert "refused before any motion" in r.output
    assert not out.exists()  # nothing written


@pytest.mark.parametrize("example", sorted(p.parent.name for p in EXAMPLES.glob("*/task.yaml")))
def test_every_example_plan_passes_the_content_check(example: str) -> None:
    assert content_problems(to_plan(plan_dict(example))) == []


def test_the_bounds_agree_with_the_task_schema() -> None:
    from costream_compiler import mesh_inline
    from costream_compiler.schema import bounds

    for name in (
        "MAX_POSITION_M", "MIN_SIZE_M", "MAX_SIZE_M", "MIN_MASS_KG", "MAX_MASS_KG",
        "MAX_STIFFNESS_NPM", "MIN_MESH_SCALE", "MAX_MESH_SCALE",
    ):  # fmt: skip
        assert getattr(scene_checks, name) == getattr(bounds, name), name
    assert scene_checks.MAX_MESH_VERTICES == mesh_inline.MAX_MESH_VERTICES
