"""A real GelSight Mini (a USB camera) or a recorded video of one, as tactile frames.

The Mini shows the gel lit from three sides in three colours; a contact tilts the gel
surface and shifts each pixel's colour. The calibration file maps that colour change to
the gel's surface gradient with the first-order photometric model of GelSight's
photometric stereo (Johnson & Adelson 2009 fit a per-pixel lookup table; over the small
slopes of a grasp a linear map of the same data is the first-order version, and it is
what a press of a calibration ball fits in one least-squares solve)::

    ΔI(u, v) = I(u, v) - I_0(u, v) = M · [∂d/∂x, ∂d/∂y]ᵀ        (ΔI in [0, 1] per channel)

with ``I_0`` the no-contact background (the first frames of the stream, or a stored
image), ``d`` the gel indentation (m) and ``M`` a 3x2 matrix (RGB per unit slope). Per
pixel the gradient is the least-squares solution ``pinv(M) ΔI``; the normal (out of the
gel, as :class:`~costream_runtime.tactile.gelsight_sim.TactileFrame` and the simulated
sensor define it) is ``(∂d/∂x, ∂d/∂y, 1) / ‖·‖``; the height map is the gradient field
integrated by Frankot–Chellappa (least squares in Fourier space), zero at the
background's median; the contact mask is where the colour change or the indentation
exceeds the calibration's thresholds. The frames feed the same NormalFlow estimator the
simulated sensor feeds (:class:`costream_runtime.tactile.normalflow.NormalFlowTracker`).

Calibration file (YAML)::

    sensor: gelsight_mini
    width_px: 320            # frames are resized to this
    height_px: 240
    mm_per_pixel: 0.0634
    rgb_per_slope: [[ 0.9, -0.5], [-0.9, -0.5], [0.0, 1.0]]   # M: rows R, G, B
    contact_threshold: 0.02  # |ΔI| (max over channels) above this is contact
    depth_threshold_m: 1.0e-5
    background_frames: 5     # frames averaged into I_0 at the start of the stream
    background_image: null   # or a PNG next to the file (then no frames are used)
    # where the gel sits on the Franka Hand (``--robot --tactile``; see
    # costream_runtime.franka.tactile.T_tcp_pad): all optional, defaults below
    pad_finger: left         # the finger carrying the sensor: left (+y of the TCP) or right
    pad_height_m: 0.0        # gel centre along the TCP z from the TCP
    pad_inset_m: 0.0         # gel surface behind the finger's inner face (toward the finger)
    pad_yaw_deg: 0.0         # the image turned about the gel normal (camera mounting)

The pad fields' defaults are the standard Franka Hand fingertip: Franka's TCP (0.1034 m
from the flange) lies between the fingertips, and libfranka's width is the distance
between their inner faces (``franka_description`` ``franka_hand.xacro``: finger joints
0.0584 m from the hand frame, the rubber tip's centre 0.04525 m above them, so 0.25 mm
above the TCP; the simulated hand puts it at the TCP's height). A GelSight Mini mounted in
place of a fingertip sets them for its mount.

Reading needs OpenCV (``pip install 'costream[gelsight]'``); a device is given as its
index (``"0"``) or path (``/dev/video0``), a recording as its file.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from costream_runtime.tactile.gelsight_sim import TactileFrame

_FIELDS = {
    "sensor",
    "width_px",
    "height_px",
    "mm_per_pixel",
    "rgb_per_slope",
    "contact_threshold",
    "depth_threshold_m",
    "background_frames",
    "background_image",
    "pad_finger",
    "pad_height_m",
    "pad_inset_m",
    "pad_yaw_deg",
}


class CalibrationError(ValueError):
    """A calibration file that cannot be used (names the file and the field)."""


@dataclass(frozen=True)
class GelSightCalibration:
    width_px: int = 320
    height_px: int = 240
    mm_per_pixel: float = 0.0634
    rgb_per_slope: tuple[tuple[float, float], ...] = ((0.9, -0.5), (-0.9, -0.5), (0.0, 1.0))
    contact_threshold: float = 0.02
    depth_threshold_m: float = 1e-5
    background_frames: int = 5
    background_image: Path | None = None
    sensor: str = "gelsight_mini"
    pad_finger: str = "left"
    pad_height_m: float = 0.0
    pad_inset_m: float = 0.0
    pad_yaw_deg: float = 0.0

    @property
    def M(self) -> np.ndarray:
        return np.asarray(self.rgb_per_slope, dtype=float)

    @classmethod
    def load(cls, path: Path) -> GelSightCalibration:
        import yaml

        path = Path(path)
        try:
            d = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as e:
            raise CalibrationError(f"{path}: cannot read the calibration: {e}") from None
        if not isinstance(d, dict):
            raise CalibrationError(f"{path}: expected a mapping of calibration fields")
        unknown = set(d) - _FIELDS
        if unknown:
            raise CalibrationError(
                f"{path}: unknown field(s) {', '.join(sorted(unknown))}; valid: "
                f"{', '.join(sorted(_FIELDS))}"
            )
        kw: dict[str, Any] = {}
        for name in ("width_px", "height_px", "background_frames"):
            if name in d:
                v = d[name]
                if (
                    not isinstance(v, int)
                    or isinstance(v, bool)
                    or v < (0 if "frames" in name else 8)
                ):
                    raise CalibrationError(
                        f"{path}: {name}: expected a positive integer, got {v!r}"
                    )
                kw[name] = v
        for name in ("mm_per_pixel", "contact_threshold", "depth_threshold_m"):
            if name in d:
                v = d[name]
                if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                    raise CalibrationError(f"{path}: {name}: expected a positive number, got {v!r}")
                kw[name] = float(v)
        if "rgb_per_slope" in d:
            M = np.asarray(d["rgb_per_slope"], dtype=object)
            ok = M.shape == (3, 2) and all(
                isinstance(x, (int, float)) and math.isfinite(x) for x in M.ravel()
            )
            if not ok:
                raise CalibrationError(
                    f"{path}: rgb_per_slope: expected 3 rows (R, G, B) of 2 numbers (the "
                    "colour change per unit slope along x and y)"
                )
            Mf = M.astype(float)
            if np.linalg.matrix_rank(Mf, tol=1e-6) < 2:
                raise CalibrationError(
                    f"{path}: rgb_per_slope: the two slope directions give the same colour "
                    "change (rank < 2): the calibration cannot separate them"
                )
            kw["rgb_per_slope"] = tuple(tuple(r) for r in Mf.tolist())
        if d.get("background_image") is not None:
            img = path.parent / str(d["background_image"])
            if not img.is_file():
                raise CalibrationError(f"{path}: background_image: no file {img}")
            kw["background_image"] = img
        if "sensor" in d:
            kw["sensor"] = str(d["sensor"])
        if "pad_finger" in d:
            if d["pad_finger"] not in ("left", "right"):
                raise CalibrationError(
                    f"{path}: pad_finger: expected left or right, got {d['pad_finger']!r}"
                )
            kw["pad_finger"] = d["pad_finger"]
        for name, bound in (("pad_height_m", 0.05), ("pad_inset_m", 0.03), ("pad_yaw_deg", 360)):
            if name in d:
                v = d[name]
                ok = isinstance(v, (int, float)) and not isinstance(v, bool)
                if not ok or not math.isfinite(v) or abs(v) > bound:
                    raise CalibrationError(
                        f"{path}: {name}: expected a number within +-{bound}, got {v!r}"
                    )
                kw[name] = float(v)
        return cls(**kw)


def integrate_gradients(gx: np.ndarray, gy: np.ndarray, step_m: float) -> np.ndarray:
    """Frankot–Chellappa: the height field whose gradient is closest (least squares) to
    ``(gx, gy)`` (dimensionless slopes on a grid of ``step_m``), mean zero.

    Real-input transforms (``scipy.fft.rfft2``: half the spectrum of the mirrored field;
    the Nyquist column's derivative taken at +pi rather than -pi, a 1e-4 relative change)."""
    from scipy import fft

    H, W = gx.shape
    # mirror to make the field periodic (no wrap-around seams)
    gxe = np.block([[gx, -gx[:, ::-1]], [gx[::-1, :], -gx[::-1, ::-1]]])
    gye = np.block([[gy, gy[:, ::-1]], [-gy[::-1, :], -gy[::-1, ::-1]]])
    wx = 2 * np.pi * np.fft.rfftfreq(2 * W)[None, :]
    wy = 2 * np.pi * np.fft.fftfreq(2 * H)[:, None]
    Gx, Gy = fft.rfft2(gxe), fft.rfft2(gye)
    den = wx**2 + wy**2
    den[0, 0] = 1.0
    Z = (-1j * wx * Gx - 1j * wy * Gy) / den
    Z[0, 0] = 0.0
    z = fft.irfft2(Z, s=(2 * H, 2 * W))[:H, :W]
    return z * step_m


class GelSightDecoder:
    """Colour frames to :class:`TactileFrame` through a :class:`GelSightCalibration`."""

    def __init__(self, cal: GelSightCalibration) -> None:
        self.cal = cal
        self.P = np.linalg.pinv(cal.M)  # 2x3
        self.background: np.ndarray | None = None
        self._bg_sum: np.ndarray | None = None
        self._bg_n = 0
        if cal.background_image is not None:
            self.background = self._load_image(cal.background_image)

    def _load_image(self, path: Path) -> np.ndarray:
        cv2 = _cv2()
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise CalibrationError(f"background_image: cannot decode {path}")
        return self.to_rgb(img)

    def to_rgb(self, bgr: np.ndarray) -> np.ndarray:
        """An OpenCV BGR image as float RGB in [0, 1] at the calibration's size."""
        c = self.cal
        if bgr.ndim != 3 or bgr.shape[2] != 3:
            raise ValueError(f"expected a colour frame (H, W, 3), got shape {bgr.shape}")
        if bgr.shape[:2] != (c.height_px, c.width_px):
            cv2 = _cv2()
            bgr = cv2.resize(bgr, (c.width_px, c.height_px), interpolation=cv2.INTER_AREA)
        scale = 65535.0 if bgr.dtype == np.uint16 else 255.0
        return bgr[..., ::-1].astype(float) / scale

    def learning(self) -> bool:
        """Still averaging the background from the first frames."""
        return self.background is None

    def add_background(self, rgb: np.ndarray) -> None:
        self._bg_sum = rgb.copy() if self._bg_sum is None else self._bg_sum + rgb
        self._bg_n += 1
        if self._bg_n >= max(1, self.cal.background_frames):
            self.background = self._bg_sum / self._bg_n

    def decode(self, rgb: np.ndarray, t_s: float | None = None) -> TactileFrame:
        """Normal, indentation and contact maps of one frame (background known)."""
        if self.background is None:
            raise RuntimeError("no background yet: the first frames build it")
        c = self.cal
        dI = rgb - self.background
        g = dI @ self.P.T  # (H, W, 2): slopes of the indentation along x (cols), y (rows)
        gx, gy = g[..., 0], g[..., 1]
        n = np.stack([gx, gy, np.ones_like(gx)], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        depth = integrate_gradients(gx, gy, c.mm_per_pixel * 1e-3)
        colour = np.abs(dI).max(axis=-1) > c.contact_threshold
        depth -= float(np.median(depth[~colour])) if (~colour).any() else float(depth.min())
        depth = np.maximum(depth, 0.0)
        mask = colour & (depth > c.depth_threshold_m)
        flat = ~mask
        n[flat] = (0.0, 0.0, 1.0)
        depth[flat] = 0.0
        return TactileFrame(n, depth, mask, t_s, float(depth.max()))


def _cv2() -> Any:
    try:
        import cv2
    except ImportError:
        raise ImportError(
            "reading a GelSight camera or video needs OpenCV: pip install 'costream[gelsight]'"
        ) from None
    return cv2


class GelSightVideoSource:
    """Frames of a GelSight camera (device index or path) or a recorded video file.

    Iterating yields :class:`TactileFrame` per frame once the background is built; the
    frame time is the stream's own (``CAP_PROP_POS_MSEC``; frame index / fps when the
    container gives none).
    """

    def __init__(self, source: str | int | Path, calibration: GelSightCalibration) -> None:
        cv2 = _cv2()
        self.decoder = GelSightDecoder(calibration)
        src: Any = source
        if isinstance(source, str) and source.isdigit():
            src = int(source)
        elif isinstance(source, Path) or (isinstance(source, str) and not source.isdigit()):
            p = Path(source)
            if not p.exists():
                raise FileNotFoundError(f"GelSight source {p}: no such device or file")
            src = str(p)
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise OSError(f"GelSight source {source!r}: OpenCV cannot open it")
        fps = float(self.cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if math.isfinite(fps) and fps > 0 else 25.0
        self.n_read = 0

    def read(self) -> tuple[np.ndarray, float] | None:
        """The next frame as RGB in [0, 1] at the calibration's size, and its time."""
        cv2 = _cv2()
        ok, bgr = self.cap.read()
        if not ok:
            return None
        t_ms = float(self.cap.get(cv2.CAP_PROP_POS_MSEC) or 0.0)
        t = t_ms / 1e3 if t_ms > 0 else self.n_read / self.fps
        self.n_read += 1
        return self.decoder.to_rgb(bgr), t

    def __iter__(self) -> Iterator[TactileFrame]:
        while (r := self.read()) is not None:
            rgb, t = r
            if self.decoder.learning():
                self.decoder.add_background(rgb)
                continue
            yield self.decoder.decode(rgb, t)

    def close(self) -> None:
        self.cap.release()


def encode_frame(
    frame: TactileFrame, cal: GelSightCalibration, background: np.ndarray
) -> np.ndarray:
    """The colour image the calibration's model predicts for ``frame`` (RGB in [0, 1]):
    the forward model, for synthetic recordings and for checking a calibration."""
    n = frame.normal
    gx, gy = n[..., 0] / n[..., 2], n[..., 1] / n[..., 2]
    return np.clip(background + np.stack([gx, gy], axis=-1) @ cal.M.T, 0.0, 1.0)
