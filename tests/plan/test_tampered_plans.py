"""Tampered plans: every one is refused by `verify` and `run` with exit 2, a located
message, no traceback and nothing run — whether or not it was resealed.

Resealing (recomputing ``plan_sha256``) is what an attacker or a careless editor does; the
hash then passes, so what refuses the plan is its typed model, the runtime's safety
envelope (``runtime/envelopes/franka_panda.yaml``) and, in ``costream verify``, the
calibration's levels.
"""

from __future__ import annotations

import json
import os
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_plan.io import canonical_json, plan_hash
from tests.plan_builders import plan_dict

runner = CliRunner()
Edit = Callable[[dict[str, Any]], None]


def reseal(d: dict[str, Any]) -> dict[str, Any]:
    return d | {"plan_sha256": plan_hash(d)}


def _stage(d: dict[str, Any], name: str) -> dict[str, Any]:
    return next(s for s in d["stages"] if s["name"] == name)


def _set(path: str, value: Any) -> Edit:
    """An edit ``stages.insert.controller.stiffness.2`` -> value (names address stages)."""

    def edit(d: dict[str, Any]) -> None:
        keys = path.split(".")
        node: Any = d
        if keys[0] == "stages":
            node, keys = _stage(d, keys[1]), keys[2:]
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        last = keys[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return edit


def _drop_failure_guards(d: dict[str, Any]) -> None:
    for s in d["stages"]:
        s["guards"]["failure"] = []
        s["recovery"] = []


def _all_grasp_forces(value: float) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        d["platform"]["gripper"]["grasp_force_n"] = value
        for s in d["stages"]:
            if s["gripper"]["command"] == "close":
                s["gripper"]["force_n"] = value

    return edit


def _force_guard(value: float) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        for s in d["stages"]:
            s["bounds"]["force_n"] = value
            for g in s["guards"]["failure"]:
                if g["type"] == "excess_force":
                    g["force_n"] = value

    return edit


def _speed_up(factor: float) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        m = _stage(d, "approach")["motion"]
        m["t"] = [t / factor for t in m["t"]]

    return edit


def _move_anchor(dx: float) -> Edit:
    def edit(d: dict[str, Any]) -> None:
        a = _stage(d, "insert")["anchor"]
        a["pos"][0] += dx

    return edit


def _search(step_m: float, axis: list[float]) -> Edit:
    """The insertion's no_progress rule turned into a search_retry of this step and axis."""

    def edit(d: dict[str, Any]) -> None:
        st = _stage(d, "insert")
        st["recovery"] = [r for r in st["recovery"] if r["on"] != "no_progress"] + [
            {"on": "no_progress", "action": "search_retry", "max_retries": 4,
             "back_off_m": 0.01, "search": {"axis_I": axis, "step_m": step_m}}
        ]  # fmt: skip

    return edit


def _old_limits(d: dict[str, Any]) -> None:
    d["platform"]["limits"] = {"joint_torque_nm": [500.0] * 7, "joint_torque_rate_nmps": 1e9}


# (edit, a phrase the message must contain)
RESEALED: dict[str, tuple[Edit, str]] = {
    "torque limits of 500 Nm (a field the runtime never reads)": (
        _old_limits,
        "platform.limits: Extra inputs are not permitted",
    ),
    "stiffness 1e7 N/m": (
        _set("stages.insert.controller.stiffness.0", 1e7),
        "stages[4].controller.stiffness[0] (x) = 1e+07 N/m exceeds the envelope's 3000 N/m",
    ),
    "control rate 1 Hz": (_set("platform.control_rate_hz", 1.0), "runs at 1000 Hz"),
    "every failure guard removed": (
        _drop_failure_guards,
        "stages[0].guards.failure: the 'timeout' guard is required and missing",
    ),
    "grasp force 1000 N": (_all_grasp_forces(1000.0), "gripper.force_n = 1000 N exceeds"),
    "force guard 1e6 N": (_force_guard(1e6), "bounds.force_n = 1e+06 N exceeds"),
    "admittance correction 10 m": (
        _set("stages.insert.controller.admittance.max_correction.0", 10.0),
        "admittance.max_correction[0] (x) = 10 exceeds the envelope's 0.01",
    ),
    "admittance deadband 100 N (contact forces left unanswered)": (
        _set("stages.insert.controller.admittance.deadband.0", 100.0),
        "admittance.deadband[0] (x) = 100 exceeds the envelope's 5",
    ),
    "admittance mass 1e-6 kg": (
        _set("stages.insert.controller.admittance.mass.2", 1e-6),
        "admittance.mass[2] (z) = 1e-06 is below the envelope's 0.5",
    ),
    "a search stepping the anchor 5 cm at a time": (
        _search(0.05, [1.0, 0.0, 0.0]),
        "search.step_m x 2 = 0.1 m exceeds the envelope's 0.01 m",
    ),
    "a search along the insertion axis": (
        _search(0.001, [0.0, 0.0, 1.0]),
        "search.axis_I: must be a unit vector across the task frame's z",
    ),
    "stage timeout 1e9 s": (_set("stages.insert.bounds.timeout_s", 1e9), "timeout_s = 1e+09 s"),
    "motion 100x faster": (_speed_up(100.0), "linear speed of its samples"),
    "anchor 10 m away": (_move_anchor(10.0), "distance of the commanded TCP from the base"),
    "residual stepped (no slew)": (
        _set("stages.insert.composition.residual_rate", None),
        "composition.residual_rate: missing",
    ),
    "stiffness as a string": (
        _set("stages.insert.controller.stiffness.0", "300"),
        "stages[4].controller.stiffness[0]: Input should be a valid number",
    ),
    "a guard of an unknown type": (
        _set("stages.insert.guards.failure.0.type", "ignore_everything"),
        "stages[4].guards.failure[0]",
    ),
    "a stiffness vector of 5 axes": (
        _set("stages.insert.controller.stiffness", [300.0] * 5),
        "stages[4].controller.stiffness",
    ),
    "a negative damping": (
        _set("stages.insert.controller.damping.0", -5.0),
        "stages[4].controller.damping[0]: Input should be greater than or equal to 0",
    ),
    "a joint start beyond its limit": (_set("scene.robot.q.3", 0.5), "scene.robot.q[3] = 0.5"),
    "a non-unit anchor quaternion": (
        _set("stages.insert.anchor.quat_wxyz", [2.0, 0.0, 0.0, 0.0]),
        "anchor.quat_wxyz: not a unit quaternion",
    ),
    "stages out of order": (_set("stages.insert.index", 1), "stages are numbered in order"),
    "another schema version": (_set("schema_version", "costream.plan/99"), "costream.plan/99"),
    "a platform without an envelope": (_set("platform.id", "ur5e"), "ur5e"),
}


def _tampered(tmp_path: Path, edit: Edit, resealed: bool = True) -> Path:
    d = plan_dict("drill_insertion")
    edit(d)
    p = tmp_path / "plan.json"
    p.write_text(canonical_json(reseal(d) if resealed else d) + "\n", encoding="utf-8")
    return p


def _refused(args: list[str], phrase: str, out: Path | None = None) -> str:
    r = runner.invoke(app, args)
    text = r.output
    assert r.exit_code == 2, text
    assert ("Traceback" not in text and r.exception is None) or isinstance(r.exception, SystemExit)
    assert phrase in text, text
    if out is not None:
        assert not out.exists()  # refused before any motion: no run folder
    return text


@pytest.mark.parametrize("case", sorted(RESEALED))
def test_resealed_plan_is_refused_by_verify_and_run(tmp_path: Path, case: str) -> None:
    edit, phrase = RESEALED[case]
    p = _tampered(tmp_path, edit)
    _refused(["verify", str(p)], phrase)
    out = tmp_path / "run"
    text = _refused(["run", str(p), "--sim", "--out", str(out)], phrase)
    assert "running" not in text and not out.exists()


def test_explain_refuses_a_malformed_plan_with_its_json_path(tmp_path: Path) -> None:
    p = _tampered(tmp_path, _set("stages.insert.controller.stiffness.0", "300"))
    _refused(["explain", str(p)], "stages[4].controller.stiffness[0]")


def test_a_small_edit_inside_the_envelope_is_caught_by_the_calibration(tmp_path: Path) -> None:
    """310 N/m is well inside the envelope, but no calibrated level gives it."""
    p = _tampered(tmp_path, _set("stages.insert.controller.stiffness.0", 310.0))
    _refused(["verify", str(p)], "= 310 is not a calibrated stiffness (levels: 300, 1000, 2000)")


@pytest.mark.parametrize(
    ("text", "phrase"),
    [
        ('{"schema_version": "costream.plan/2", "x": NaN}', "literal NaN"),
        ('{"schema_version": "costream.plan/2", "x": Infinity}', "literal Infinity"),
        ('{"schema_version": "costream.plan/2", "x": -Infinity}', "literal -Infinity"),
        ('{"schema_version": "costream.plan/2", "x": 1e999}', "overflows to infinity"),
        ("[" * 100000 + "]" * 100000, "nested 100000 levels deep"),
        ('{"a": ' * 50 + "1" + "}" * 50, "nested 50 levels deep"),
        ('{"schema_version": "costream.plan/2", "stages": [', "not valid JSON"),
        ("", "1:1: not valid JSON"),
        ("[1, 2]", "a plan is a JSON object"),
        ('{"schema_version": "costream.plan/2"}', "plan hash mismatch"),
        ("\x00\xff\xfe garbage", "binary file (NUL byte)"),
    ],
)
def test_broken_files_are_refused_with_a_message(tmp_path: Path, text: str, phrase: str) -> None:
    p = tmp_path / "plan.json"
    p.write_text(text, encoding="utf-8", errors="surrogateescape")
    for cmd in (["verify"], ["explain"], ["run", "--sim"]):
        _refused([cmd[0], str(p), *cmd[1:]], phrase)


def test_a_truncated_plan_gives_line_and_column(tmp_path: Path) -> None:
    good = canonical_json(plan_dict("press_button"))
    p = tmp_path / "plan.json"
    p.write_text(good[: len(good) // 2])
    _refused(["verify", str(p)], f"{p}:1:")


def test_invalid_utf8_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "plan.json"
    p.write_bytes(b'{"a": "\xff\xfe"}')
    _refused(["verify", str(p)], "not UTF-8 text")


def test_special_files_are_not_read(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)  # opening a FIFO for reading would block forever
    for path in (str(fifo), str(tmp_path), "/dev/zero"):
        _refused(["verify", path], "expected a regular file as the plan file")
    _refused(["verify", str(tmp_path / "missing.json")], "plan file not found")


def test_mutated_plans_never_crash_verify(tmp_path: Path) -> None:
    """A seeded mutation fuzzer over plan JSON: each mutant is accepted or refused with
    exit 2 and a message; never a traceback or another exit code."""
    base = plan_dict("press_button")
    rng = random.Random(1234)
    values: list[Any] = [None, True, -1, 0, 1e308, -1e308, 1e-300, "x", "", [], {}, [0.0] * 7]
    p = tmp_path / "plan.json"
    outcomes = {0: 0, 2: 0}
    n = int(os.environ.get("COSTREAM_FUZZ_PLANS", "150"))
    for _ in range(n):
        d = json.loads(json.dumps(base))
        # pick a random leaf or container and replace, delete or duplicate it
        node: Any = d
        path: list[Any] = []
        while isinstance(node, dict | list) and node and rng.random() < 0.85:
            key = rng.choice(list(node)) if isinstance(node, dict) else rng.randrange(len(node))
            path.append(key)
            parent, node = node, node[key]
        if not path:
            continue
        op = rng.random()
        if op < 0.6:
            parent[path[-1]] = rng.choice(values)
        elif op < 0.8 and isinstance(parent, dict):
            del parent[path[-1]]
        elif isinstance(parent, list):
            parent.append(parent[path[-1]])
        else:
            parent[path[-1] + "_extra"] = node
        p.write_text(canonical_json(reseal(d)) + "\n")
        r = runner.invoke(app, ["verify", str(p)])
        assert r.exit_code in (0, 2), (path, r.output, r.exception)
        assert r.exception is None or isinstance(r.exception, SystemExit), (path, r.exception)
        if r.exit_code == 2:
            assert "error" in r.output and "Traceback" not in r.output
        outcomes[r.exit_code] += 1
    assert outcomes[2] > 0.5 * n  # most mutations of a plan must be refused
