"""End to end in the real MuJoCo simulation: compile, run, judge in the world, report.

Four simulated runs per module (compiled once): the drill insertion through the CLI and
through :func:`run_plan_sim` (same seed, so their logs must be identical), the first stage
with another seed (different sensor noise), and a world whose bore is smaller than the bit
(the insert stage's guards fire, back-off-and-retry spends its budget, the run safe-stops).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.compiler import compile_task
from costream_compiler.plan import write_plan
from costream_plan.io import canonical_json, plan_hash, seal
from costream_plan.se3 import SE3
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

runner = CliRunner()
BIT_DIAMETER_M = 0.008
SMALL_BORE_M = 0.0078  # 0.2 mm smaller than the bit
SAFE_STOP_HOLD_S = 0.5  # the executor holds the measured pose this long after a safe stop


@pytest.fixture(scope="module")
def plan() -> dict[str, Any]:
    return compile_task(EXAMPLES / "drill_insertion" / "task.yaml")


@pytest.fixture(scope="module")
def plan_path(plan: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("plan") / "plan.json"
    write_plan(plan, p)
    return p


def _load_run(run_dir: Path) -> tuple[dict[str, np.ndarray], list[dict[str, Any]], dict]:
    with np.load(run_dir / "log.npz") as f:
        log = {k: f[k] for k in f.files}
    events = json.loads((run_dir / "events.json").read_text())
    summary = json.loads((run_dir / "summary.json").read_text())
    return log, events, summary


@pytest.fixture(scope="module")
def cli_run(plan_path: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("cli") / "run"
    res = runner.invoke(app, ["run", str(plan_path), "--sim", "--seed", "0", "--out", str(out)])
    return {"result": res, "dir": out}


@pytest.fixture(scope="module")
def api_run(plan: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("api") / "run"
    lines: list[str] = []
    summary = run_plan_sim(plan, RunOptions(seed=0, out_dir=out, verbose=False), lines.append)
    return {"summary": summary, "dir": out, "lines": lines}


# ---- the drill insertion succeeds in the world ------------------------------------------------
@pytest.mark.slow
def test_cli_run_succeeds_and_writes_a_run_folder(cli_run: dict[str, Any], plan: Any) -> None:
    pd = plan.model_dump(mode="json")
    res = cli_run["result"]
    assert res.exit_code == 0, res.output
    for st in pd["stages"]:
        assert f"stage {st['name']} ({st['kind']})" in res.output  # progress per stage
    assert "SUCCESS: 7/7 stages" in res.output
    # the world check as lines a person reads (issue #33), forces labelled
    assert re.search(r"\n +depth \d+\.\d\d mm of 20\.00 \(±0\.80\) ✓\n", res.output), res.output
    assert " N estimated (wrench estimate), " in res.output and " N true (simulator)" in res.output
    run_dir: Path = cli_run["dir"]
    for f in ("log.npz", "events.json", "summary.json"):
        assert (run_dir / f).is_file()
    log, events, summary = _load_run(run_dir)
    assert summary["task_success"] is True and summary["completed"] is True
    assert summary["stages_done"] == summary["stages_total"] == len(pd["stages"])
    assert summary["plan_sha256"] == pd["plan_sha256"]
    # the per-tick log: 1 kHz, every stage, consistent columns
    t = log["t_s"]
    assert np.allclose(np.diff(t), 0.001, atol=1e-9)
    assert set(np.unique(log["stage"]).astype(int)) == set(range(len(pd["stages"])))
    assert t[-1] == pytest.approx(summary["duration_s"], abs=0.002)
    for name, width in (("p_cmd", 3), ("p_meas", 3), ("wrench", 6), ("residual", 6), ("tau", 7)):
        assert log[name].shape == (len(t), width) and np.all(np.isfinite(log[name]))
    # within the runtime envelope's joint torque limits (runtime/envelopes/franka_panda.yaml)
    assert np.all(np.abs(log["tau"]) <= np.array([87.0] * 4 + [12.0] * 3))
    # events: each stage starts once, in order, and ends in a success
    starts = [e["stage"] for e in events if e["kind"] == "stage_start"]
    assert starts == [s["name"] for s in pd["stages"]]
    assert [e["stage"] for e in events if e["kind"] == "success"] == starts
    assert not [e for e in events if e["kind"] in ("failure", "recovery", "safe_stop")]


@pytest.mark.slow
def test_success_is_judged_in_the_world(cli_run: dict[str, Any], plan: Any) -> None:
    pd = plan.model_dump(mode="json")
    _, _, summary = _load_run(cli_run["dir"])
    world = summary["world"]
    assert world["ok"] is True
    (chk,) = [c for c in world["checks"] if c.get("stage") == "insert"]
    bore = next(
        a for o in pd["scene"]["objects"] for a in o.get("affordances", []) if a["id"] == "bore"
    )
    # at the end of the insertion, before the hand opened, the bit's tip is in the bore at
    # the planned depth (sub-millimetre), centred within the clearance, aligned
    ins = chk["in_place"]
    assert abs(ins["depth_m"] - chk["planned_depth_m"]) <= 0.8e-3
    assert ins["lateral_m"] <= 0.5 * (bore["diameter"] - BIT_DIAMETER_M) + 1e-4
    assert ins["tilt_deg"] <= 3.0
    # after release it rests in the bore (at most down to its floor) and the hand let go
    rel = chk["after_release"]
    assert rel["ok"] and rel["let_go"] and rel["depth_m"] <= bore["depth"] + 1e-3
    assert chk["object"] == "drill_bit"
    assert all(f["ok"] for f in world["stage_forces"])


@pytest.mark.slow
def test_report_writes_pngs(cli_run: dict[str, Any]) -> None:
    res = runner.invoke(app, ["report", str(cli_run["dir"])])
    assert res.exit_code == 0, res.output
    for name in ("force.png", "pose_error.png"):
        p = cli_run["dir"] / name
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 10_000
    assert runner.invoke(app, ["report", str(cli_run["dir"] / "nope")]).exit_code == 2


# ---- determinism -----------------------------------------------------------------------------
@pytest.mark.slow
def test_run_plan_sim_succeeds(api_run: dict[str, Any]) -> None:
    s = api_run["summary"]
    assert s["task_success"] is True and s["stages_done"] == 7
    assert s["timing"]["real_time_factor"] > 0
    assert any(line.startswith("SUCCESS") for line in api_run["lines"])


@pytest.mark.slow
def test_same_plan_and_seed_give_identical_logs(
    cli_run: dict[str, Any], api_run: dict[str, Any]
) -> None:
    log_a, ev_a, sum_a = _load_run(cli_run["dir"])
    log_b, ev_b, sum_b = _load_run(api_run["dir"])
    assert log_a.keys() == log_b.keys()
    for k in log_a:
        assert np.array_equal(log_a[k], log_b[k]), k
    assert ev_a == ev_b
    sum_a.pop("timing")
    sum_b.pop("timing")
    assert sum_a == sum_b


@pytest.mark.slow
def test_a_different_seed_gives_different_noise(plan: Any, api_run: dict[str, Any]) -> None:
    pd = plan.model_dump(mode="json")
    first = seal(pd | {"stages": pd["stages"][:1]})  # pre_grasp only: a short run
    out = api_run["dir"].parent / "seed1"
    s = run_plan_sim(first, RunOptions(seed=1, out_dir=out, verbose=False), lambda _: None)
    assert s["stages_done"] == 1 and s["seed"] == 1
    log1, _, _ = _load_run(out)
    log0, _, _ = _load_run(api_run["dir"])
    n = min(len(log1["t_s"]), int(np.sum(log0["stage"] == 0)))
    assert n > 1000
    np.testing.assert_array_equal(log1["t_s"][:n], log0["t_s"][:n])
    # the estimated wrench carries the sensed-torque noise: it differs tick by tick ...
    assert not np.array_equal(log1["wrench"][:n], log0["wrench"][:n])
    assert np.mean(np.any(log1["wrench"][:n] != log0["wrench"][:n], axis=1)) > 0.9
    # ... while the motion is the same to well under a millimetre
    assert np.abs(log1["p_meas"][:n] - log0["p_meas"][:n]).max() < 1e-3


# ---- a world that cannot succeed -----------------------------------------------------------
@pytest.fixture(scope="module")
def failing_run(plan: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    bad = plan.model_dump(mode="json")
    for obj in bad["scene"]["objects"]:
        for aff in obj.get("affordances", []):
            if aff["id"] == "bore":
                aff["diameter"] = SMALL_BORE_M
    d = tmp_path_factory.mktemp("small_bore")
    write_plan(seal(bad), d / "plan.json")
    res = runner.invoke(app, ["run", str(d / "plan.json"), "--sim", "--out", str(d / "run")])
    return {"result": res, "dir": d / "run", "plan": bad}


@pytest.mark.slow
def test_small_bore_ends_in_a_safe_stop(failing_run: dict[str, Any]) -> None:
    res = failing_run["result"]
    assert res.exit_code == 1, res.output
    assert "FAILED" in res.output
    # the failing stage and the guard's value first (issue #33)
    assert re.search(r"^FAILED at insert: (no_progress|excess_force) guard: ", res.output, re.M)
    assert re.search(r"depth [\d.]+ mm of 20\.00 \(±0\.80\) ✗", res.output), res.output
    _, events, summary = _load_run(failing_run["dir"])
    assert summary["task_success"] is False and summary["completed"] is False
    assert [s["outcome"] for s in summary["stages"]] == ["done"] * 4 + ["safe_stop"]
    ins = summary["stages"][4]
    assert ins["name"] == "insert"
    plan_ins = failing_run["plan"]["stages"][4]
    budget = {r["on"]: r.get("max_retries", 0) for r in plan_ins["recovery"]}
    # the world says the bit did not go in
    (chk,) = [c for c in summary["world"]["checks"] if c.get("stage") == "insert"]
    assert chk["ok"] is False and chk["in_place"]["depth_m"] < 0.5 * chk["planned_depth_m"]
    assert "after_release" not in chk  # the run stopped before any release
    # events of the insert stage: failure -> recovery (until the budget is spent) -> safe stop;
    # a `reground` recovery also reports how far the re-observed anchor moved
    ev = [e for e in _insert_events(events) if e["kind"] != "reground"]
    kinds = [e["kind"] for e in ev]
    guard = ev[0]["guard"]
    assert guard in ("no_progress", "excess_force")
    n = budget[guard]
    assert n >= 1 and ins["retries"] == n
    assert kinds == ["failure", "recovery"] * n + ["failure", "safe_stop"]
    assert all(e["guard"] == guard for e in ev)
    assert "budget exhausted" in ev[-1]["detail"]
    action = next(r["action"] for r in plan_ins["recovery"] if r["on"] == guard)
    for i in range(n):
        assert f"{action} (attempt {i + 1}/{n})" in ev[2 * i + 1]["detail"]
    for e in ev:
        assert set(e) == {"t_s", "stage", "kind", "guard", "value", "detail"}
        assert np.isfinite(e["value"]) and e["t_s"] > 0.0
    if guard == "no_progress":  # the stall that fired it, s: measured afresh per attempt
        timeout_s = next(g for g in plan_ins["guards"]["failure"] if g["type"] == guard)
        assert all(e["value"] >= timeout_s["timeout_s"] for e in ev)
    assert [e["t_s"] for e in ev] == sorted(e["t_s"] for e in ev)
    # the safe stop holds the pose for a while, then the run ends
    assert summary["duration_s"] == pytest.approx(ev[-1]["t_s"] + SAFE_STOP_HOLD_S, abs=0.01)


@pytest.mark.slow
def test_the_html_report_of_a_safe_stop_shows_it(failing_run: dict[str, Any]) -> None:
    res = runner.invoke(app, ["report", str(failing_run["dir"]), "--html"])
    assert res.exit_code == 0, res.output
    page = (failing_run["dir"] / "report.html").read_text()
    assert "FAILED" in page and 'class="stage stage-stopped"' in page
    assert '<tr class="safe_stop">' in page and '<tr class="recovery">' in page
    assert "excess_force limit: insert 25 N" in page  # the stage's guard limit is drawn
    assert "record the run with" in page  # no video: the page says how to get one


def _insert_events(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [e for e in events if e["stage"] == "insert" and e["kind"] != "stage_start"]


@pytest.mark.slow
def test_small_bore_each_back_off_rewinds_then_replays(failing_run: dict[str, Any]) -> None:
    """Each recovery backs the command off to the measured progress minus the rule's
    back-off distance along the task frame's z, then replays the motion, before the next
    failure fires."""
    log, events, _ = _load_run(failing_run["dir"])
    plan_ins = failing_run["plan"]["stages"][4]
    ev = _insert_events(events)
    guard = ev[0]["guard"]
    # the bore is where the plan says (only its size differs), so re-grounding moves the
    # anchor by the perception noise only; the back-off is measured in the plan's frame
    assert all(e["value"] < 0.002 for e in ev if e["kind"] == "reground")
    T_W_I = SE3.from_dict(plan_ins["anchor"])
    tcp_in_tool_z = SE3.from_dict(plan_ins["T_tool_tcp"]).translation[2]  # tool z = task z
    z_cmd_tool = (log["p_cmd"] - T_W_I.translation) @ T_W_I.rotation[:, 2] - tcp_in_tool_z
    back = next(r["back_off_m"] for r in plan_ins["recovery"] if r["on"] == guard)
    t = log["t_s"]
    recoveries = [e for e in ev if e["kind"] == "recovery"]
    failures = [e for e in ev if e["kind"] == "failure"][1:]
    assert recoveries
    for e, nxt in zip(recoveries, failures, strict=True):
        at, until = np.searchsorted(t, [e["t_s"], nxt["t_s"]])
        after = z_cmd_tool[at:until]
        assert after.min() == pytest.approx(log["progress"][at] - back, abs=0.0015)
        assert after[-1] > after.min() + 0.5 * back


# ---- the plan verifier guards the runtime ----------------------------------------------------
def test_tampered_plan_is_refused_and_nothing_runs(plan: Any, tmp_path: Path) -> None:
    bad = plan.model_dump(mode="json")
    bad["stages"][4]["controller"]["stiffness"][2] = 5000.0  # edited after compilation
    p = tmp_path / "plan.json"
    p.write_text(json.dumps(bad))
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", str(p), "--sim", "--out", str(out)])
    assert res.exit_code == 2
    assert "hash mismatch" in res.output
    assert "running" not in res.output and not out.exists()
    # re-sealed, its hash is right, but the runtime's envelope still refuses it
    p.write_text(canonical_json(bad | {"plan_sha256": plan_hash(bad)}))
    res = runner.invoke(app, ["run", str(p), "--sim", "--out", str(out)])
    assert res.exit_code == 2 and "runtime safety envelope" in res.output
    assert "stages[4].controller.stiffness[2] (z) = 5000 N/m exceeds" in res.output
    assert "running" not in res.output and not out.exists()


def test_run_without_sim_is_refused(plan_path: Path, tmp_path: Path) -> None:
    res = runner.invoke(app, ["run", str(plan_path), "--out", str(tmp_path / "run")])
    assert res.exit_code == 2 and not (tmp_path / "run").exists()


# `costream eval` (randomised trials, tables, --jobs, --resume): tests/runtime/test_eval.py


@pytest.mark.slow
def test_gpu_insertion_seats_the_card_in_the_slot() -> None:
    from costream_compiler.compiler import compile_task
    from costream_runtime.run import RunOptions, run_plan_sim
    from tests.conftest import EXAMPLES

    gpu = compile_task(EXAMPLES / "gpu_insertion" / "task.yaml")
    s = run_plan_sim(gpu, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    assert s["task_success"], s["world"]
    (chk,) = [c for c in s["world"]["checks"] if c.get("stage") == "insert"]
    ins = chk["in_place"]
    assert abs(ins["depth_m"] - chk["planned_depth_m"]) <= 0.8e-3 and ins["tilt_deg"] < 2.0
    assert abs(ins["yaw_deg"]) < 5.0  # a slot is not round: the card's yaw is judged too
    assert [st["outcome"] for st in s["stages"]] == ["done"] * 8  # through `home`


@pytest.mark.slow
def test_run_can_choose_the_python_reference_tick(tmp_path: Path) -> None:
    from tests.conftest import EXAMPLES

    write_plan(compile_task(EXAMPLES / "press_button" / "task.yaml"), tmp_path / "plan.json")
    args = ["run", str(tmp_path / "plan.json"), "--sim", "--quiet"]
    res = runner.invoke(app, [*args, "--tick", "python"])
    assert res.exit_code == 0, res.output  # the press succeeds in the world on the reference
    assert "(python tick)" in res.output
    bad = runner.invoke(app, [*args, "--tick", "fortran"])
    assert bad.exit_code == 2
    assert "valid choices: compiled, python" in bad.output
