"""``costream run --video`` and ``costream report --html`` / ``eval --html`` end to end.

One short simulated run (the drill insertion's first two stages, ~7 s simulated) through
the command line with a bare ``--video`` at 4 frames per second, and the same plan and
seed without a video (the video must not change the run). The video is decoded back with
imageio-ffmpeg; the HTML pages are loaded in headless Chromium, whose laid-out page a
script in it writes into ``#render-check`` (``--dump-dom``).
"""

from __future__ import annotations

import html
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app, main
from costream_compiler.cli_args import optional_values
from costream_compiler.compiler import compile_task
from costream_compiler.plan import write_plan
from costream_plan.io import seal
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

runner = CliRunner()
FPS = 4
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
)  # fmt: skip


@pytest.fixture(scope="module")
def drill_plan() -> Any:
    return compile_task(EXAMPLES / "drill_insertion" / "task.yaml")


@pytest.fixture(scope="module")
def short_plan(drill_plan: Any) -> Any:
    pd = drill_plan.model_dump(mode="json")
    return seal(pd | {"stages": pd["stages"][:2]})  # pre_grasp, grasp


@pytest.fixture(scope="module")
def video_run(short_plan: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("video")
    write_plan(short_plan, d / "plan.json")
    argv = ["costream", "run", str(d / "plan.json"), "--sim", "--out", str(d / "run"),
            "--video-fps", str(FPS), "--video"]  # fmt: skip
    mp = pytest.MonkeyPatch()
    mp.setattr(sys, "argv", argv)
    mp.setenv("MUJOCO_GL", "egl")
    try:
        with pytest.raises(SystemExit) as ex:
            main()  # the console script: a bare --video goes through its argv rewrite
    finally:
        mp.undo()
    return {"code": ex.value.code, "dir": d / "run"}


@pytest.fixture(scope="module")
def plain_run(short_plan: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plain") / "run"
    run_plan_sim(short_plan, RunOptions(seed=0, out_dir=out, verbose=False), lambda _m: None)
    return out


def test_a_bare_video_option_gets_an_empty_value() -> None:
    assert optional_values(["run", "p", "--video"]) == ["run", "p", "--video="]
    assert optional_values(["run", "p", "--video", "--sim"]) == ["run", "p", "--video=", "--sim"]
    assert optional_values(["run", "p", "--video", "a.mp4"]) == ["run", "p", "--video", "a.mp4"]
    assert optional_values(["run", "--", "--video"]) == ["run", "--", "--video"]


def test_video_arguments_are_refused_before_the_run(tmp_path: Path, short_plan: Any) -> None:
    write_plan(short_plan, tmp_path / "plan.json")
    base = ["run", str(tmp_path / "plan.json"), "--sim"]
    # bare, and no --out: the run folder is runs/NAME/ (issue #33), so the bare form is
    # accepted; the bad fps is what stops it, before the run
    res = runner.invoke(app, [*base, "--video", "", "--video-fps", "0"])
    assert res.exit_code == 2 and "give --out DIR" not in res.output and "--video-fps" in res.output
    res = runner.invoke(app, [*base, "--video", str(tmp_path / "v.avi")])
    assert res.exit_code == 2 and "must end in .mp4" in res.output
    res = runner.invoke(app, [*base, "--video", str(tmp_path / "v.mp4"), "--video-fps", "0"])
    assert res.exit_code == 2 and "--video-fps" in res.output
    assert "running" not in res.output and not (tmp_path / "v.mp4").exists()


@pytest.mark.slow
def test_the_video_decodes_with_one_frame_per_frame_time(video_run: dict[str, Any]) -> None:
    import imageio_ffmpeg

    assert video_run["code"] == 1  # two stages place nothing: the world judge says so
    run = video_run["dir"]
    summary = json.loads((run / "summary.json").read_text())
    info = json.loads((run / "video.json").read_text())
    path = run / "video.mp4"  # a bare --video: into the run folder
    assert path.is_file() and info["path"] == str(path)
    expected = math.floor(summary["duration_s"] * FPS + 1e-9) + 1  # t = 0, 1/fps, ... end
    assert info["frames"] == expected
    n_frames, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert n_frames == expected and secs == pytest.approx(expected / FPS, abs=1.0 / FPS)
    # decoded by the ffmpeg imageio-ffmpeg ships (its read_frames generator can leave a
    # pipe open when ffmpeg exits first, which pytest's warnings-as-errors would catch)
    w, h = info["size"]
    assert (w, h) == (2 * 640, 360)  # overview | closeup
    raw = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path), "-f", "rawvideo",
         "-pix_fmt", "rgb24", "-"],
        capture_output=True, check=True,
    ).stdout  # fmt: skip
    assert len(raw) == expected * w * h * 3
    frames = list(np.frombuffer(raw, dtype=np.uint8).reshape(expected, h, w, 3))
    # the cameras saw something (not a black or blank frame) and the scene moved
    assert all(10 < f.mean() < 245 and f.std() > 10 for f in frames[:: max(1, expected // 5)])
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 1.0
    assert summary["timing"]["video_frames"] == expected


@pytest.mark.slow
def test_stages_are_the_chapters_and_key_frames_are_kept(video_run: dict[str, Any]) -> None:
    from costream_runtime.video import read_chapters

    run = video_run["dir"]
    events = json.loads((run / "events.json").read_text())
    starts = [e for e in events if e["kind"] == "stage_start"]
    chapters = read_chapters(run / "video.mp4")
    assert [c["title"] for c in chapters] == [f"{e['stage']} ({e['detail']})" for e in starts]
    assert [c["start_s"] for c in chapters] == pytest.approx([e["t_s"] for e in starts], abs=2e-3)
    info = json.loads((run / "video.json").read_text())
    whys = [k["why"] for k in info["keyframes"]]
    assert whys[0] == "pre_grasp start" and whys[-1] == "end" and "grasp start" in whys
    assert all((run / k["file"]).is_file() for k in info["keyframes"])


@pytest.mark.slow
def test_the_video_does_not_change_the_run(video_run: dict[str, Any], plain_run: Path) -> None:
    def load(d: Path) -> tuple[dict[str, np.ndarray], Any, dict[str, Any]]:
        with np.load(d / "log.npz") as f:
            log = {k: f[k] for k in f.files}
        summary = json.loads((d / "summary.json").read_text())
        summary.pop("timing")
        return log, json.loads((d / "events.json").read_text()), summary

    log_a, ev_a, sum_a = load(video_run["dir"])
    log_b, ev_b, sum_b = load(plain_run)
    assert log_a.keys() == log_b.keys()
    for k in log_a:
        assert np.array_equal(log_a[k], log_b[k]), k
    assert ev_a == ev_b and sum_a == sum_b
    assert not (plain_run / "video.json").exists()


def _chromium_dom(page: Path) -> str:
    """The page's DOM after load, from headless Chromium (a fresh, empty profile)."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail("headless Chromium is needed: apt-get install -y chromium (make test does)")
    with tempfile.TemporaryDirectory() as profile:
        res = subprocess.run(
            [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--window-size=1200,900",
             "--virtual-time-budget=5000", "--dump-dom", page.resolve().as_uri()],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout


def _render_check(dom: str) -> dict[str, Any]:
    m = re.search(r'<pre id="render-check"[^>]*>(.*?)</pre>', dom, re.S)
    assert m and m.group(1).strip(), "the page's check script did not run"
    return json.loads(html.unescape(m.group(1)))


@pytest.mark.slow
def test_the_html_report_renders_its_plots_in_chromium(video_run: dict[str, Any]) -> None:
    run = video_run["dir"]
    res = runner.invoke(app, ["report", str(run), "--html"])
    assert res.exit_code == 0, res.output
    page = run / "report.html"
    text = page.read_text()
    assert "http://" not in text and "https://" not in text  # self-contained
    check = _render_check(_chromium_dom(page))
    plots = check["plots"]
    for name in ("timeline", "force", "force-axes", "pose-error", "tactile-residual", "gripper"):
        p = plots[name]
        assert p["width"] > 500 and p["height"] > 40, (name, p)
    for name in ("force", "force-axes", "pose-error", "gripper"):
        assert plots[name]["points"] > 100, (name, plots[name])
    assert plots["timeline"]["stages"] == 2
    assert plots["force"]["limits"] == 1  # the grasp stage's excess_force limit
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stages"][1]["excess_force_n"] == 10.0
    info = json.loads((run / "video.json").read_text())
    assert check["frames"] == len(info["keyframes"]) and check["video"] is True
    assert "object_in_gripper" in text  # the events table


@pytest.mark.slow
def test_the_eval_page_links_each_trial_to_its_run(video_run: dict[str, Any], tmp_path) -> None:
    from costream_compiler.evaluation.html_report import write_eval_html
    from costream_compiler.evaluation.runner import run_folder_name, tabulate
    from costream_runtime.report_html import make_html_report

    out = tmp_path / "ev"
    recs = []
    for seed, ok in ((0, True), (1, False)):
        rec = {"task": "drill_insertion", "condition": "full", "seed": seed, "perturb": None,
               "success": ok, "failed_stage": None if ok else "insert",
               "failure_reason": None if ok else "safe_stop: no_progress = 2.5",
               "true_peak_force_n": 3.0, "duration_s": 7.0, "wall_s": 9.0}  # fmt: skip
        rec["run_dir"] = run_folder_name(("drill_insertion", "full", seed, ""))
        shutil.copytree(video_run["dir"], out / rec["run_dir"])
        (out / rec["run_dir"] / "report.html").unlink(missing_ok=True)
        recs.append(rec)
    make_html_report(out / recs[0]["run_dir"])  # the second trial's folder has no page
    (out / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    table = tabulate(recs, ["full"])
    page = write_eval_html(out, table)
    dom = _chromium_dom(page)
    check = _render_check(dom)
    assert check["plots"]["success"]["width"] > 500 and check["plots"]["success"]["points"] == 1
    links = re.findall(r'<a class="run-link" href="([^"]+)"', dom)
    run0, run1 = (f"runs/drill_insertion/full/seed{s}" for s in (0, 1))
    assert links == [f"{run0}/report.html", f"{run1}/"]
    assert all((out / link).exists() for link in links)
    assert "1/2" in dom


def test_the_closeup_camera_looks_at_the_task_frame(drill_plan: Any) -> None:
    import mujoco

    from costream_runtime.run import task_focus_W
    from costream_runtime.sim.world_builder import CAMERAS, build_world

    full = drill_plan
    focus = np.asarray(task_focus_W(full))
    bore = next(st for st in full.stages if st.name == "insert").anchor.to_se3().translation
    assert np.allclose(focus, bore)  # the last stage that acts on a target: the insertion
    scene = full.scene.model_dump(mode="json")
    model, info = build_world(scene, camera_focus_W=focus)
    assert info.cameras == CAMERAS and "closeup" in CAMERAS and "overview" in CAMERAS
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "closeup")
    pos, R = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    to_focus = (focus - pos) / np.linalg.norm(focus - pos)
    assert float(-R[:, 2] @ to_focus) > 0.9999  # a camera looks along its -z
    assert 0.25 < np.linalg.norm(focus - pos) < 0.5
