"""The hardware tactile path: the GelSight estimator in its own process, read by the loop
through shared memory (runtime/franka/tactile.py), and the pad pose in the TCP frame.

No estimator is mocked: the child process decodes a real (lossless) video file synthesised
from the simulated sensor through the calibration's photometric model, as
test_gelsight_video.py does, and tracks it with NormalFlow; the test plays the 1 kHz loop.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime.composer import Composer, Stamped
from costream_runtime.franka.tactile import HardwareTactileResidual, T_tcp_pad
from costream_runtime.tactile.gelsight_sim import CylinderShape, HelicalFlutes, render
from costream_runtime.tactile.gelsight_video import GelSightCalibration, encode_frame

from .test_composer import make_stage

cv2 = pytest.importorskip("cv2")

R_M, IND_M = 0.004, 0.8e-3
BIT = CylinderShape(R_M, 0.06, HelicalFlutes(runout_z_m=0.0))
T_REF = SE3.from_translation([0.0, 0.0, R_M]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])
FPS = 25
N_BG, N_STILL, N_SLIDE, N_HOLD = 4, 12, 50, 40
SLIDE_M = 1.0e-3  # along the pad's x, over N_SLIDE frames (0.5 mm/s)
CAL_TEXT = """\
sensor: gelsight_mini
width_px: 160
height_px: 120
mm_per_pixel: 0.1268
rgb_per_slope: [[0.9, -0.5], [-0.9, -0.5], [0.0, 1.0]]
contact_threshold: 0.02
depth_threshold_m: 1.0e-5
background_frames: 4
"""


def slide_at(i: int) -> float:
    """The bit's slide (m, along the pad's x) in contact frame ``i`` (0 = the first)."""
    return SLIDE_M * min(max(i - N_STILL, 0), N_SLIDE) / N_SLIDE


def write_slip_video(d: Path) -> tuple[Path, Path]:
    """A GelSight recording: no contact, the bit pressed still, sliding 1 mm, held."""
    cal_path = d / "cal.yaml"
    cal_path.write_text(CAL_TEXT)
    # recorded at the simulated sensor's 320 x 240 (0.0634 mm/px); decoded at the
    # calibration's 160 x 120 (the decoder resizes), which tracks at 25 Hz on this loaded
    # 2-core machine (320 x 240: ~90 ms a frame here under the evaluation's load)
    rec = GelSightCalibration()
    H, W = rec.height_px, rec.width_px
    yy, xx = np.mgrid[0:H, 0:W]
    bg = np.stack(
        [0.45 + 0.05 * xx / W, 0.50 - 0.04 * yy / H, 0.40 + 0.03 * (xx + yy) / (W + H)], -1
    )
    path = d / "slip.mkv"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), FPS, (W, H))
    assert w.isOpened()
    for _ in range(N_BG):
        w.write(np.round(bg * 255).astype(np.uint8)[..., ::-1])
    last = None
    for i in range(N_STILL + N_SLIDE + N_HOLD):
        x = slide_at(i)
        if last is None or x != last[0]:
            f = render(BIT, SE3.from_translation([x, 0, 0]) @ T_REF, indentation_m=IND_M)
            last = (x, np.round(encode_frame(f, rec, bg) * 255).astype(np.uint8)[..., ::-1])
        w.write(last[1])
    w.release()
    return path, cal_path


@pytest.fixture(scope="module")
def slip_video(tmp_path_factory) -> tuple[Path, Path]:
    return write_slip_video(tmp_path_factory.mktemp("tactile_proc"))


def run_loop(tac, seconds: float, t0: float, on_tick=None) -> tuple[list, np.ndarray]:
    """The 1 kHz loop's side: ``due``/``update`` every millisecond on the monotonic
    clock; returns the estimates with the loop time they arrived and each call's cost."""
    got, cost = [], []
    t_next = time.monotonic()
    while (now := time.monotonic()) - t0 < seconds:
        t_s = now - t0
        c0 = time.perf_counter()
        if tac.due(t_s):
            got.append((t_s, tac.update(t_s)))
        cost.append(time.perf_counter() - c0)
        if on_tick is not None:
            on_tick(t_s)
        t_next += 1e-3
        time.sleep(max(0.0, t_next - time.monotonic()))
    return got, np.asarray(cost)


def test_the_process_tracks_a_slip_video_and_the_loop_reads_it_at_25_hz(slip_video):
    video, cal = slip_video
    width = 0.008
    tac = HardwareTactileResidual(str(video), cal, width_m=lambda: width)
    try:
        t0 = time.monotonic()
        assert tac.set_reference(0.0)  # the grasp closed: the next frame is the reference
        assert tac.take_grasp_offset() is None
        assert "observed frame" in tac.grasp_note
        got, cost = run_loop(tac, 3.2, t0)
    finally:
        tac.close()
    assert tac.error is None, tac.error
    n = len(got)
    # the recording plays at 25 fps from the reference on: ~3.2 s x 25 Hz estimates
    assert n >= 0.85 * 3.2 * FPS, n
    stamps = np.array([e.t_s for _, e in got])
    arrived = np.array([t for t, _ in got])
    gaps = np.diff(stamps)
    assert abs(np.median(gaps) - 1 / FPS) < 2e-3, np.median(gaps)
    age = arrived - stamps  # the stamp is the capture time on the loop's clock
    assert (age >= 0).all() and np.median(age) < 0.06 and age.max() < 0.5, (
        np.median(age),
        age.max(),
    )
    # the stamps are the frames' true capture times: one frame interval apart in the stream
    stream = np.asarray(tac.stream_t_s[:n])
    # (in the median: a child the loaded machine holds back stamps a frame late, when
    # cap.read() returned, as a live camera's frame would be)
    assert np.median(np.abs(np.diff(stamps) - np.diff(stream))) < 2e-3
    # what the process tracked: the slide since the reference frame, within 0.1 mm
    i_ref = round(stream[0] * FPS) - N_BG
    T_tcp_s = T_tcp_pad(width, GelSightCalibration.load(cal))
    for (_, e), ts in zip(got, stream, strict=True):
        assert e.ok and not e.lost_track
        true_dx = slide_at(round(ts * FPS) - N_BG) - slide_at(i_ref)
        assert np.linalg.norm(e.D.translation - [true_dx, 0, 0]) < 0.1e-3, (ts, e.D.translation)
        expect = T_tcp_s @ e.D.inverse() @ T_tcp_s.inverse()
        assert np.allclose(e.residual_tcp.matrix(), expect.matrix(), atol=1e-12)
    assert max(abs(e.D.translation[0]) for _, e in got) > 0.8e-3  # the slide was seen
    err = max(np.linalg.norm(e.D.translation - [slide_at(round(ts * FPS) - N_BG)
                                                - slide_at(i_ref), 0, 0])
              for (_, e), ts in zip(got, stream, strict=True))  # fmt: skip
    print(f"\n{n} estimates in 3.2 s, age when read median {np.median(age) * 1e3:.1f} ms, max "
          f"{age.max() * 1e3:.1f} ms, largest slide error {err * 1e3:.3f} mm")  # fmt: skip
    # the loop's side never waits: a counter read per tick, a 21-float copy on a new one
    # (a non-real-time, loaded machine may preempt any call: the tail bounds are loose)
    assert_never_waits(cost)


@pytest.mark.parametrize("fallback", ["zero", "hold_last"])
def test_a_killed_process_goes_stale_and_the_composer_falls_back(slip_video, fallback):
    video, cal = slip_video
    tac = HardwareTactileResidual(str(video), cal, width_m=lambda: 0.008)
    stage = make_stage(
        anchor=SE3.identity(),
        samples=[SE3.identity(), SE3.identity()],
        times_s=[0.0, 100.0],
        fallback={"anchor": "hold_last", "motion": "hold_pose", "residual": fallback},
    )
    comp = Composer(stage)
    state: dict = {"residual": None, "killed_at": None, "fallbacks": [], "xi": []}

    def tick(t_s: float) -> None:
        c = comp.compose(t_s, t_s, Stamped(SE3.identity(), 0.0), state["residual"])
        state["fallbacks"].append((t_s, c.fallbacks))
        state["xi"].append((t_s, c.residual_twist_F.copy()))

    try:
        t0 = time.monotonic()
        assert tac.set_reference(0.0)
        got, _ = run_loop(
            tac, 2.0, t0, on_tick=lambda t: (state.update(residual=_res(tac, t)), tick(t))
        )
        assert len(got) > 15
        os.kill(tac.pid, signal.SIGKILL)
        t_kill = time.monotonic() - t0
        got2, cost = run_loop(
            tac, 2.8, t0, on_tick=lambda t: (state.update(residual=_res(tac, t)), tick(t))
        )
    finally:
        tac.close()
    # at most the estimate published just before the kill arrives after it
    assert len(got2) <= 1
    last_stamp = (got2 or got)[-1][1].t_s
    after = [(t, f) for t, f in state["fallbacks"] if t > t_kill]
    fresh = [f for t, f in after if t - last_stamp <= 0.2 - 2e-3]
    stale = [f for t, f in after if t - last_stamp > 0.2 + 2e-3]
    assert all(not f for f in fresh)
    assert stale and all(f == (f"residual_stale->{fallback}",) for f in stale)
    xi_stale = [x for t, x in state["xi"] if t - last_stamp > 0.2 + 2e-3 and t > t_kill]
    xi_last = [x for t, x in state["xi"] if t <= last_stamp + 0.2 - 2e-3][-1]
    assert np.abs(xi_last).max() > 1e-5  # a residual was applied before
    if fallback == "zero":
        assert all(not x.any() for x in xi_stale)
    else:
        assert all(np.allclose(x, xi_last) for x in xi_stale)
    assert_never_waits(cost)
    assert "stopped" in tac.unavailable
    assert not tac.set_reference(3.0)  # a new grasp finds no process: no residual


def assert_never_waits(cost: np.ndarray) -> None:
    p = {q: float(np.percentile(cost, q)) * 1e3 for q in (50, 99, 99.9)}
    print(f"due+update per tick: median {p[50]:.4f} ms, p99 {p[99]:.4f} ms, p99.9 "
          f"{p[99.9]:.4f} ms, max {cost.max() * 1e3:.3f} ms over {len(cost)} ticks")  # fmt: skip
    # Not a speed target: a loop that waited for the next frame (40 ms at 25 Hz) would show
    # it on one tick in 40, far above this percentile; a rare preemption of the shared
    # machine would not (a p99.9 of 4 ms was seen under a full test suite's load).
    assert p[50] < 0.1 and p[99] < 1.0, p


def _res(tac, t_s: float) -> Stamped | None:
    e = tac.last
    if e is None or tac.T_tcp_s is None:
        return None
    return Stamped(e.residual_tcp if e.ok else None, e.t_s)


@pytest.mark.parametrize("width", [0.0, 0.008, 0.03, 0.08])
def test_the_pad_pose_formula_matches_the_simulated_hand(width):
    """``T_tcp_pad`` (the Franka Hand's finger geometry, default mount) against the sim
    model's gelsight_pad site at the same opening (SimTactileSource.T_tcp_sensor)."""
    import mujoco

    from costream_runtime.reactive import SimTactileSource
    from costream_runtime.robot_model import RobotModel
    from costream_runtime.sim.mujoco_backend import MujocoBackend

    from .test_mujoco_backend import grasp_scene

    scene, _ = grasp_scene(RobotModel.load())
    b = MujocoBackend(scene)
    b.data.qpos[b._fin_q] = width / 2  # both fingers: the opening is their travel's sum
    mujoco.mj_forward(b.model, b.data)
    assert b.read().gripper_width_m == pytest.approx(width)
    T_sim = SimTactileSource(b, "drill_bit", None, 0).T_tcp_sensor()
    T = T_tcp_pad(width, GelSightCalibration())
    dt_m, dr_rad = T.distance(T_sim)
    assert dt_m < 1e-6 and dr_rad < 1e-6, (T.matrix(), T_sim.matrix())


def test_the_pad_mount_fields_move_the_pad(tmp_path):
    p = tmp_path / "cal.yaml"
    p.write_text("pad_finger: right\npad_height_m: 0.002\npad_inset_m: 0.001\npad_yaw_deg: 90\n")
    cal = GelSightCalibration.load(p)
    T = T_tcp_pad(0.02, cal)
    assert np.allclose(T.translation, [0.0, -0.009, 0.002])
    assert np.allclose(T.rotation[:, 2], [0, 1, 0])  # the gel faces the left finger
    for bad, field in (("pad_finger: middle\n", "pad_finger"), ("pad_inset_m: 1\n", "pad_inset")):
        p.write_text(bad)
        with pytest.raises(ValueError, match=field):
            GelSightCalibration.load(p)
