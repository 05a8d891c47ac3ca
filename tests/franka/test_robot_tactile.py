"""``costream run --robot HOST --tactile SOURCE --tactile-calibration FILE``: the options'
checks (exit 2 before the robot is touched) and a run against franka-sim with the GelSight
process (a synthesised recording) beside the 1 kHz loop, compared with a run without it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from costream_runtime.franka.run import tactile_stages

from .conftest import REPO, _compile, _fr3_task
from .test_robot_run import _cli

cv2 = pytest.importorskip("cv2")

CAL = """\
sensor: gelsight_mini
width_px: 160
height_px: 120
mm_per_pixel: 0.1268
background_frames: 4
"""


@pytest.fixture(scope="module")
def insert_plan(tmp_path_factory) -> Path:
    """The drill plan's first five stages for the FR3, up to the insertion (the stage that
    asks for the tactile residual: x, y, rx, ry)."""
    base = tmp_path_factory.mktemp("fr3_insert")
    return _compile(_fr3_task(REPO / "examples" / "drill_insertion", base / "insert", stages=5))


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> tuple[Path, Path]:
    """A 60 s GelSight recording: no contact (4 frames), then the bit pressed and sliding
    back and forth along the pad's x by +-0.3 mm (period 4 s), as a live sensor's stream."""
    from costream_plan.se3 import SE3
    from costream_runtime.tactile.gelsight_sim import CylinderShape, HelicalFlutes, render
    from costream_runtime.tactile.gelsight_video import GelSightCalibration, encode_frame

    d = tmp_path_factory.mktemp("fr3_tactile")
    (d / "cal.yaml").write_text(CAL)
    rec = GelSightCalibration()  # recorded at the simulated sensor's 320 x 240
    H, W = rec.height_px, rec.width_px
    yy, xx = np.mgrid[0:H, 0:W]
    bg = np.stack(
        [0.45 + 0.05 * xx / W, 0.50 - 0.04 * yy / H, 0.40 + 0.03 * (xx + yy) / (W + H)], -1
    )
    bit = CylinderShape(0.004, 0.06, HelicalFlutes(runout_z_m=0.0))
    T_ref = SE3.from_translation([0.0, 0.0, 0.004]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])
    path = d / "press.mkv"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 25, (W, H))
    for _ in range(4):
        w.write(np.round(bg * 255).astype(np.uint8)[..., ::-1])
    cache: dict[int, np.ndarray] = {}
    for i in range(60 * 25):
        k = round(0.3e-3 * np.sin(2 * np.pi * i / 100) / 20e-6)  # 20 um steps
        if k not in cache:
            f = render(bit, SE3.from_translation([k * 20e-6, 0, 0]) @ T_ref, indentation_m=8e-4)
            cache[k] = np.round(encode_frame(f, rec, bg) * 255).astype(np.uint8)[..., ::-1]
        w.write(cache[k])
    w.release()
    return path, d / "cal.yaml"


def test_tactile_options_are_checked_before_the_robot_is_touched(fr3_plans, recording, tmp_path):
    plan = str(fr3_plans["short"])
    video, cal = map(str, recording)
    bad_cal = tmp_path / "bad.yaml"
    bad_cal.write_text("rgb_per_slope: [[1, 0], [2, 0], [3, 0]]\n")
    cases = [
        (["--sim", "--tactile", video, "--tactile-calibration", cal], "--tactile is for --robot"),
        (["--sim", "--tactile-calibration", cal], "--tactile-calibration is for --robot"),
        (["--robot", "127.0.0.1", "--tactile", video], "needs --tactile-calibration"),
        (["--robot", "127.0.0.1", "--tactile-calibration", cal], "without --tactile"),
        (
            ["--robot", "127.0.0.1", "--tactile", str(tmp_path / "none.mkv"),
             "--tactile-calibration", cal],
            "--tactile: .*none.mkv: no such device or video file",
        ),
        (
            ["--robot", "127.0.0.1", "--tactile", video, "--tactile-calibration",
             str(tmp_path / "none.yaml")],
            "--tactile-calibration: .*none.yaml: no such file",
        ),
        (
            ["--robot", "127.0.0.1", "--tactile", video, "--tactile-calibration", str(bad_cal)],
            "--tactile-calibration: .*rgb_per_slope",
        ),
    ]  # fmt: skip
    import re

    for args, msg in cases:
        r = _cli("run", plan, *args)
        assert r.exit_code == 2, (args, r.output)
        assert re.search(msg, r.output), (args, r.output)
    # the runtime's own entry point says the same
    from costream_runtime.__main__ import main

    assert main(["run", plan, "--robot", "127.0.0.1", "--tactile", video]) == 2


def test_a_recording_that_cannot_be_read_exits_2_before_the_robot(fr3_plans, tmp_path, recording):
    junk = tmp_path / "junk.mkv"
    junk.write_bytes(b"not a video")
    r = _cli(
        "run", str(fr3_plans["short"]), "--robot", "127.0.0.1", "--realtime", "ignore",
        "--tactile", str(junk), "--tactile-calibration", str(recording[1]),
    )  # fmt: skip
    assert r.exit_code == 2, r.output
    assert "--tactile" in r.output and "cannot open" in r.output, r.output


def test_without_tactile_the_stages_that_want_it_are_named(fr3_plans):
    from costream_compiler.plan import load_verified_plan

    names = tactile_stages(load_verified_plan(fr3_plans["full"]))
    assert "insert" in names and "pre_grasp" not in names and "grasp" not in names


def _timing(s: dict) -> dict:
    t = s["timing"]
    return {k: t[k] for k in t if k.startswith(("period_", "work_", "late", "lost", "tactile_"))}


@pytest.mark.slow
def test_the_tactile_process_runs_beside_the_loop_without_disturbing_it(
    franka_sim, insert_plan, recording, tmp_path
):
    video, cal = recording
    loop = "torque"
    plain = franka_sim.drive(str(insert_plan), "--loop", loop, "--out", str(tmp_path / "plain"))
    tac = franka_sim.drive(
        str(insert_plan), "--loop", loop, "--out", str(tmp_path / "tactile"),
        "--tactile", str(video), "--tactile-calibration", str(cal),
    )  # fmt: skip
    for s in (plain, tac):
        assert s["robot_errors"] == [] and s["task_success"], s["stdout"]
    assert "warning: no --tactile source: 1 stage(s)" in plain["stdout"]
    assert "(insert)" in plain["stdout"]
    assert "warning: no --tactile source" not in tac["stdout"]
    t0, t1 = _timing(plain), _timing(tac)
    print("\nwithout --tactile:", json.dumps(t0), "\nwith --tactile:   ", json.dumps(t1))
    # the process ran beside the loop and the insertion read what it published, each
    # estimate stamped with its frame's capture time (never after it arrived)
    events = json.loads((tmp_path / "tactile" / "events.json").read_text())
    ref = [e for e in events if e["kind"] == "tactile_reference"]
    assert ref and "observed frame" in ref[0]["detail"], events
    rows = np.load(tmp_path / "tactile" / "log.npz")["tactile"]
    ins = next(st for st in tac["stages"] if st["name"] == "insert")
    assert len(rows) >= 5 and (rows[:, 0] >= ins["t_start_s"] - 1e-9).all(), rows[:, :2]
    age = rows[:, 0] - rows[:, 1]  # the loop time it arrived - its capture stamp
    assert (age >= 0).all() and (np.diff(rows[:, 1]) > 0).all()
    assert rows[:, 2].all()  # ok: the pressed bit is tracked
    assert t1["tactile_frames"] >= t1["tactile_estimates"] == len(rows)
    print(
        f"insert: {len(rows)} estimates in {ins['t_end_s'] - ins['t_start_s']:.2f} s of robot "
        f"time, age median {np.median(age) * 1e3:.0f} ms, max {age.max() * 1e3:.0f} ms"
    )
    # the loop period is not disturbed beyond this shared machine's run-to-run spread
    # (five pairs measured here: medians 1.014-1.044 ms without the process, 1.007-1.057
    # ms with it; lost-command ticks 5-72 without, 12-54 with)
    assert abs(t1["period_median_ms"] - t0["period_median_ms"]) < 0.1
    assert t1["period_p99_ms"] < max(1.5 * t0["period_p99_ms"], t0["period_p99_ms"] + 0.3)
    assert t1["lost_cycle_ticks"] <= 0.05 * tac["timing"]["ticks"]
