"""A GelSight recording as tactile frames: colour video -> normal / height / contact maps
through a calibration file -> the NormalFlow estimator (real OpenCV decoding of a real
video file; the video is synthesised from the simulated sensor through the calibration's
photometric model, quantised to 8 bits and written losslessly)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime.tactile.gelsight_sim import (
    CylinderShape,
    HelicalFlutes,
    contact_motion,
    render,
)
from costream_runtime.tactile.gelsight_video import (
    CalibrationError,
    GelSightCalibration,
    GelSightVideoSource,
    encode_frame,
)
from costream_runtime.tactile.normalflow import NormalFlowTracker

cv2 = pytest.importorskip("cv2")

R_M, IND_M = 0.004, 0.8e-3
BIT = CylinderShape(R_M, 0.06, HelicalFlutes(runout_z_m=0.0))
T_REF = SE3.from_translation([0.0, 0.0, R_M]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])
MOTIONS = [
    ([1e-3, 0, 0], [0, 0, 0]),
    ([0, -0.8e-3, 0], [0, 0, 4]),
    ([0.5e-3, 0.4e-3, 0], [0, 0, -3]),
]
CAL_TEXT = """\
sensor: gelsight_mini
width_px: 320
height_px: 240
mm_per_pixel: 0.0634
rgb_per_slope: [[0.9, -0.5], [-0.9, -0.5], [0.0, 1.0]]
contact_threshold: 0.02
depth_threshold_m: 1.0e-5
background_frames: 4
"""


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> tuple[Path, GelSightCalibration, list]:
    d = tmp_path_factory.mktemp("gelsight")
    (d / "cal.yaml").write_text(CAL_TEXT)
    cal = GelSightCalibration.load(d / "cal.yaml")
    H, W = cal.height_px, cal.width_px
    yy, xx = np.mgrid[0:H, 0:W]
    # the lit gel without contact: uneven, as the Mini's LEDs make it
    bg = np.stack(
        [0.45 + 0.05 * xx / W, 0.50 - 0.04 * yy / H, 0.40 + 0.03 * (xx + yy) / (W + H)], -1
    )
    poses = [T_REF] + [SE3.from_rpy_deg(p, r) @ T_REF for p, r in MOTIONS]
    truth = [render(BIT, T, indentation_m=IND_M) for T in poses]
    path = d / "press.mkv"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 25, (W, H))
    assert w.isOpened()
    flat = np.round(bg * 255).astype(np.uint8)[..., ::-1]
    for _ in range(cal.background_frames):
        w.write(flat)
    for f in truth:
        w.write(np.round(encode_frame(f, cal, bg) * 255).astype(np.uint8)[..., ::-1])
    w.release()
    return path, cal, list(zip(poses, truth, strict=True))


def test_a_recording_decodes_to_the_pressed_shape(recording):
    path, cal, truth = recording
    src = GelSightVideoSource(path, cal)
    frames = list(src)
    src.close()
    assert len(frames) == len(truth)
    assert [round(f.t_s, 3) for f in frames] == [
        round((cal.background_frames + i) / 25, 3) for i in range(len(truth))
    ]
    for f, (_, t) in zip(frames, truth, strict=True):
        iou = (f.mask & t.mask).sum() / (f.mask | t.mask).sum()
        assert iou > 0.85, iou
        both = f.mask & t.mask
        cos = np.clip((f.normal[both] * t.normal[both]).sum(-1), -1, 1)
        assert np.degrees(np.median(np.arccos(cos))) < 1.0
        rms = np.sqrt(np.mean((f.depth[both] - t.depth[both]) ** 2))
        assert rms < 0.1 * t.depth.max(), (rms, t.depth.max())


def test_the_decoded_frames_feed_the_normalflow_estimator(recording):
    path, cal, truth = recording
    src = GelSightVideoSource(str(path), cal)
    frames = list(src)
    src.close()
    tr = NormalFlowTracker(seed=0)
    tr.set_reference(frames[0].normal, frames[0].depth, frames[0].mask)
    for f, (T, _) in zip(frames[1:], truth[1:], strict=True):
        r = tr.estimate(f.normal, f.depth, f.mask)
        assert r.ok and not r.lost_track
        dt_m, dr_rad = r.T_ref_cur.distance(contact_motion(T_REF, T, IND_M))
        assert dt_m < 0.1e-3 and np.degrees(dr_rad) < 0.5, (dt_m * 1e3, np.degrees(dr_rad))


@pytest.mark.parametrize(
    "text, field",
    [
        ("rgb_per_slope: [[1, 0], [2, 0], [3, 0]]\n", "rgb_per_slope"),
        ("rgb_per_slope: [[1, 0], [0, 1]]\n", "rgb_per_slope"),
        ("mm_per_pixel: -1\n", "mm_per_pixel"),
        ("width_px: 3.5\n", "width_px"),
        ("gain: 2\n", "unknown field"),
        ("background_image: missing.png\n", "background_image"),
    ],
)
def test_a_bad_calibration_is_refused_by_name(tmp_path, text, field):
    p = tmp_path / "cal.yaml"
    p.write_text(text)
    with pytest.raises(CalibrationError, match=field):
        GelSightCalibration.load(p)


def test_a_missing_source_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such device or file"):
        GelSightVideoSource(tmp_path / "none.mkv", GelSightCalibration())
