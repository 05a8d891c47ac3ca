"""Issue #33: a failed run says what failed, in lines a person reads.

One simulated run (the press example pressing with the high force target, 18 N, and
retreating under delicate_placement's 10 N limit: the retreat starts tared at the press
force and trips as the hand leaves the button) through the CLI, without ``--out``:

* the run folder is ``runs/NAME/`` and ``costream report runs/NAME`` reads it;
* the first line names the failing stage and the value (estimated, with its limit);
* the world check is lines with ✓/✗, the true forces labelled as such;
* ``report --html`` has the task's instruction as its title and the failure first;
* the eval progress line of such a trial gives the reason, not only the stage.
"""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.evaluation.progress import failure_text
from costream_runtime.outcome_text import outcome_lines, world_lines
from tests.conftest import EXAMPLES

runner = CliRunner()


@pytest.fixture(scope="module")
def hard_press_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("hard_press")
    src = (EXAMPLES / "press_button" / "task.yaml").read_text()
    retreat_guard = "guards: {profile: rigid_insertion, success: [motion_done]"
    assert src.count(retreat_guard) == 1 and src.count("controller_profile: force_press") == 1
    task = d / "hard_press.task.yaml"
    task.write_text(
        src.replace(
            retreat_guard, retreat_guard.replace("rigid_insertion", "delicate_placement")
        ).replace("controller_profile: force_press", "controller_profile: high_force_press")
    )
    mp = pytest.MonkeyPatch()
    mp.chdir(d)
    try:
        lint = runner.invoke(app, ["lint", str(task), "--format", "concise"])
        compiled = runner.invoke(app, ["compile", str(task)])
        plan = d / "runs" / "hard_press.plan.json"
        ran = runner.invoke(app, ["run", str(plan), "--sim", "--quiet"])
        report = runner.invoke(app, ["report", "runs/hard_press", "--html"])
    finally:
        mp.undo()
    return {"dir": d, "lint": lint, "compiled": compiled, "ran": ran, "report": report}


@pytest.mark.slow
def test_lint_warns_before_the_run(hard_press_run: dict) -> None:
    r = hard_press_run["lint"]
    assert "CS118" in r.output and "'retreat' starts where 'press' pushed with 18 N" in r.output


@pytest.mark.slow
def test_run_without_out_writes_runs_name(hard_press_run: dict) -> None:
    assert hard_press_run["compiled"].exit_code == 0, hard_press_run["compiled"].output
    ran = hard_press_run["ran"]
    assert ran.exit_code == 1, ran.output
    run_dir = hard_press_run["dir"] / "runs" / "hard_press"
    assert (run_dir / "summary.json").is_file() and (run_dir / "log.npz").is_file()
    assert "run folder: runs/hard_press" in ran.output
    assert hard_press_run["report"].exit_code == 0, hard_press_run["report"].output


@pytest.mark.slow
def test_failure_first_with_stage_and_value(hard_press_run: dict) -> None:
    lines = hard_press_run["ran"].output.splitlines()
    first = next(ln for ln in lines if ln.startswith(("FAILED", "SUCCESS")))
    assert re.fullmatch(
        r"FAILED at retreat: excess_force guard: [\d.]+ N estimated > 10 N limit \(safe stop\)",
        first,
    ), first
    counts = lines[lines.index(first) + 1]
    assert re.search(r"peak force [\d.]+ N estimated .*, [\d.]+ N true", counts), counts
    # the world check as lines: the retreat's true force on the cap over its own limit
    text = "\n".join(lines)
    assert re.search(r"retreat: true contact force on the cap [\d.]+ N > 10 N ✗", text), text
    assert re.search(r"press: true contact force on the cap [\d.]+ N ≤ 50 N ✓", text), text
    assert "world check: stage=" not in text and "{'" not in text  # no raw dicts


@pytest.mark.slow
def test_html_report_title_is_the_instruction(hard_press_run: dict) -> None:
    run_dir = hard_press_run["dir"] / "runs" / "hard_press"
    summary = json.loads((run_dir / "summary.json").read_text())
    page = (run_dir / "report.html").read_text()
    assert summary["instruction"] and f"<title>{summary['instruction']}</title>" in page
    assert "<p class='failure'>Failed at retreat: excess_force guard" in page
    assert "<pre class='judge'>" in page and "<span class='fail'>" in page
    assert page.index("class='failure'") < page.index("<h2>Timeline</h2>")


@pytest.mark.slow
def test_eval_progress_line_gives_the_reason(hard_press_run: dict) -> None:
    run_dir = hard_press_run["dir"] / "runs" / "hard_press"
    s = json.loads((run_dir / "summary.json").read_text())
    rec = {"failed_stage": s["failed_stage"], "failure_reason": s["failure_reason"]}
    text = failure_text(rec)
    assert re.fullmatch(r"failed at retreat: excess_force guard [\d.]+ N \(safe stop\)", text)


def test_outcome_lines_of_a_placement() -> None:
    """The judge's placement check as lines (formatting only: the ✓/✗ follow the judge's
    own reasons)."""
    check = {
        "stage": "insert",
        "object": "drill_bit",
        "target": "fixture.bore",
        "planned_depth_m": 0.02,
        "in_place": {
            "depth_m": 0.01992,
            "lateral_m": 0.0012,
            "tilt_deg": 0.4,
            "yaw_deg": 1.0,
            "ok": False,
        },
        "tolerance": {"depth_m": 0.0001, "lateral_m": 0.001, "tilt_deg": 3.0, "yaw_deg": None},
        "reasons": ["insert in place: lateral offset 1.20 mm > 1.00 mm"],
        "ok": False,
    }
    world = {"checks": [check], "stage_forces": [], "reasons": check["reasons"], "ok": False}
    lines = world_lines(world)
    assert "    depth 19.92 mm of 20.00 (±0.10) ✓" in lines
    assert "    lateral 1.20 mm (≤ 1.00 mm) ✗" in lines
    assert "    tilt 0.40° (≤ 3.00°) ✓" in lines
    assert not any(ln.strip().startswith("yaw") for ln in lines)  # a round bore: not judged
    assert any("not judged (the run ended before the hand let go)" in ln for ln in lines)
    summary = {
        "task_success": False,
        "failed_stage": "insert",
        "failure_reason": check["reasons"][0],
        "stages_done": 7,
        "stages_total": 7,
        "duration_s": 20.0,
        "peak_force_n": 3.2,
        "world": world | {"true_peak_force_n": 4.1},
    }
    out = outcome_lines(summary)
    assert out[0] == "FAILED at insert: insert in place: lateral offset 1.20 mm > 1.00 mm"
    assert "3.2 N estimated" in out[1] and "4.1 N true" in out[1]
