"""``costream run --sim --video``: an MP4 of the run from named MuJoCo cameras.

Frames are rendered offscreen (``mujoco.Renderer``; headless: ``MUJOCO_GL=egl``) at the
frame times ``k / fps`` of *simulated* time only — the control tick does nothing else on
the other ticks, so a video costs the run what its frames cost and nothing more, and a run
with a video is the same run as one without (rendering reads ``MjData``, never writes the
physics; ``tests/runtime/test_video_report.py`` checks the logs are identical). Each frame
is the cameras side by side (default ``overview`` and ``closeup``, the task frame at about
0.4 m) with the simulated time, the stage and the guard events of the last
:data:`EVENT_SHOW_S` drawn on it (Pillow). ffmpeg (the ``imageio-ffmpeg`` package ships
it) encodes H.264 in its own process while the simulation runs; at the end the stages go
into the file as chapters and the events into its ``comment`` metadata (a stream copy, no
second encode).

Beside the video, in the run folder when there is one: ``video.json`` (path, frame count,
fps, cameras, chapters) and ``frames/*.jpg`` key frames (each stage's first frame, every
failure, recovery and safe stop, and the end) for ``costream report --html``.

Shadows and multisampling are off in these renders: on a CPU renderer (Mesa llvmpipe) the
4096-pixel shadow map made a camera image ~0.5 s instead of ~30 ms, and 4x multisampling
quadrupled what was left.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

#: frame rates accepted by ``--video-fps``
FPS_RANGE: tuple[float, float] = (1.0, 60.0)
DEFAULT_FPS = 25.0
#: cameras of a frame, left to right (runtime/sim/world_builder.py: CAMERAS)
DEFAULT_CAMERAS: tuple[str, ...] = ("overview", "closeup")
#: one camera's tile, pixels (width, height); both even, as H.264 (yuv420p) needs
DEFAULT_TILE: tuple[int, int] = (640, 360)
#: multisampling of the video's renders (the world's default, 4, made a CPU-rendered frame
#: four times as slow: ~160 vs ~40 ms a camera at 640x360 on a loaded 2-core machine)
VIDEO_MSAA_SAMPLES = 0
#: how long a guard event stays on screen, s (simulated)
EVENT_SHOW_S = 2.0
#: events that get a key frame (besides each stage's first frame and the end)
KEY_EVENTS = frozenset({"failure", "recovery", "safe_stop", "reground", "search"})
_COLOURS = {
    "success": (90, 220, 110),
    "failure": (255, 90, 80),
    "safe_stop": (255, 90, 80),
    "recovery": (255, 180, 60),
    "reground": (255, 180, 60),
    "search": (255, 180, 60),
}


class VideoError(ValueError):
    """The video cannot be made (no encoder, no offscreen GL, a bad option)."""


@dataclass(frozen=True)
class VideoOptions:
    """What ``--video`` records: the file, the frame rate, the cameras and tile size, and
    the run folder for ``video.json`` and key frames (None: the video only)."""

    path: Path
    fps: float = DEFAULT_FPS
    cameras: tuple[str, ...] = DEFAULT_CAMERAS
    tile: tuple[int, int] = DEFAULT_TILE
    run_dir: Path | None = None


def check_video_options(opts: VideoOptions) -> None:
    """Refuse what cannot work before a run starts: a frame rate out of range, an odd
    tile, an unwritable path, no encoder, no offscreen OpenGL."""
    from costream_plan.safe_io import SafeIOError, check_output_folder, check_output_path

    lo, hi = FPS_RANGE
    if not (math.isfinite(opts.fps) and lo <= opts.fps <= hi):
        raise VideoError(f"--video-fps: {opts.fps:g} is not between {lo:g} and {hi:g}")
    w, h = opts.tile
    if w % 2 or h % 2 or w < 16 or h < 16:
        raise VideoError(f"video tile {w}x{h}: width and height must be even and >= 16")
    if opts.path.suffix.lower() != ".mp4":
        raise VideoError(f"--video: {opts.path} must end in .mp4")
    try:
        if opts.path.parent.exists():
            check_output_path(opts.path, what="video (--video)")
        else:  # inside a run folder that the run creates
            check_output_folder(opts.path.parent, what="video's folder")
    except SafeIOError as e:
        raise VideoError(f"--video: {e}") from None
    ffmpeg_exe()
    prefer_headless_gl()
    try:
        import mujoco

        ctx = mujoco.GLContext(16, 16)
        ctx.make_current()
        ctx.free()
    except Exception as e:  # the GL backends raise many types (EGL, GLFW, OSMesa errors)
        raise VideoError(
            f"--video: no offscreen OpenGL ({type(e).__name__}: {e}); on a machine without a "
            "display set MUJOCO_GL=egl (or osmesa)"
        ) from None


def prefer_headless_gl() -> None:
    """Without a display and without ``MUJOCO_GL``, render with EGL (mujoco reads the
    variable once, when it is first imported: call this before that)."""
    if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"


def video_path(value: str, run_dir: Path | None) -> Path:
    """``--video``'s file: the path given, or (an empty value: a bare ``--video``)
    ``video.mp4`` in the run folder (VideoError without one)."""
    if value:
        return Path(value)
    if run_dir is None:
        raise VideoError(
            "--video without a path writes video.mp4 into the run folder: give --out DIR, "
            "or a file, e.g. --video run.mp4"
        )
    return Path(run_dir) / "video.mp4"


def ffmpeg_exe() -> str:
    """The ffmpeg that imageio-ffmpeg ships (VideoError with the install line if absent)."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoError("--video needs imageio-ffmpeg: pip install 'costream[video]'") from None
    return str(imageio_ffmpeg.get_ffmpeg_exe())


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


class VideoRecorder:
    """Renders and encodes the frames of one run (see the module docstring).

    Call :meth:`due` every tick and :meth:`capture` when it says so, :meth:`on_event` for
    every executor event, and :meth:`close` once at the end.
    """

    def __init__(self, backend: Any, opts: VideoOptions, n_stages: int, title: str) -> None:
        import mujoco

        self.opts = opts
        self.backend = backend
        self.n_stages = n_stages
        self.title = title
        self.period_s = 1.0 / opts.fps
        self.frames = 0
        self.render_s = 0.0  # wall time spent rendering and drawing (the video's cost)
        w, h = opts.tile
        for cam in opts.cameras:
            if mujoco.mj_name2id(backend.model, mujoco.mjtObj.mjOBJ_CAMERA, cam) < 0:
                raise VideoError(f"no camera {cam!r} in the world")
        q = backend.model.vis.quality
        samples, q.offsamples = q.offsamples, VIDEO_MSAA_SAMPLES  # read once, by the context
        try:
            self._renderer = mujoco.Renderer(backend.model, height=h, width=w)
        finally:
            q.offsamples = samples
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._shadow_flag = mujoco.mjtRndFlag.mjRND_SHADOW
        self.size = (w * len(opts.cameras), h)
        opts.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = opts.path.with_name(f".{opts.path.stem}.encoding.mp4")
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (ffmpeg stderr, closed at the end)
        self._ffmpeg = subprocess.Popen(
            [
                ffmpeg_exe(), "-y", "-v", "error",
                "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{self.size[0]}x{self.size[1]}",
                "-r", str(Fraction(opts.fps).limit_denominator(1000)), "-i", "-",
                "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", "20",
                "-preset", "veryfast", "-threads", "1", str(self._tmp),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=self._log,
        )  # fmt: skip
        self._font = _font(max(12, h // 22))
        self._small = _font(max(11, h // 26))
        self._stage = ""
        self._stage_i = 0
        self._recent: list[tuple[float, str, tuple[int, int, int]]] = []
        self._key_reasons: list[str] = []
        self.chapters: list[dict[str, Any]] = []
        self.events: list[str] = []
        self.keyframes: list[dict[str, Any]] = []
        self._last_frame: np.ndarray | None = None
        if opts.run_dir is not None:
            (opts.run_dir / "frames").mkdir(parents=True, exist_ok=True)

    # ---- the run calls these ---------------------------------------------------------------
    def due(self, now_s: float) -> bool:
        """Whether the frame of time ``frames / fps`` is due at simulated time ``now_s``."""
        return now_s + 1e-9 >= self.frames * self.period_s

    def on_event(self, ev: Any) -> None:
        """Stage starts become chapters; guard events go on screen and in the metadata."""
        if ev.kind == "stage_start":
            self._stage, self._stage_i = ev.stage, self._stage_i + 1
            self.chapters.append({"title": f"{ev.stage} ({ev.detail})", "start_s": ev.t_s})
            self._key_reasons.append(f"{ev.stage} start")
            return
        text = f"{ev.kind}: {ev.guard} = {ev.value:.4g}" if ev.guard else ev.kind
        colour = _COLOURS.get(ev.kind, (230, 230, 230))
        self._recent.append((ev.t_s, f"{ev.stage}: {text}", colour))
        self.events.append(f"{ev.t_s:.3f} s {ev.stage} {text}")
        if ev.kind in KEY_EVENTS:
            self._key_reasons.append(f"{ev.stage} {ev.kind} {ev.guard}".strip())

    def capture(self, now_s: float) -> None:
        """Render the cameras now, draw the overlay and send the frame to the encoder."""
        import time

        t0 = time.perf_counter()
        frame = self._overlay(self._render(), now_s)
        self._send(frame, now_s)
        self.render_s += time.perf_counter() - t0

    def _render(self) -> np.ndarray:
        r = self._renderer
        tiles = []
        for cam in self.opts.cameras:
            r.update_scene(self.backend.data, camera=cam)
            r.scene.flags[self._shadow_flag] = False
            tiles.append(r.render())
        return np.hstack(tiles)

    def close(self, end_s: float, ok: bool | None = None) -> dict[str, Any]:
        """Fill the frames up to ``end_s`` with the final state (the safe-stop hold has no
        control ticks of its own), finish the file, write chapters and ``video.json``."""
        if ok is not None:
            verdict = "SUCCESS" if ok else "FAILED"
            self._recent.append((end_s, verdict, _COLOURS["success" if ok else "failure"]))
        if self.frames * self.period_s <= end_s + 1e-9:
            self._key_reasons.append("end")
            self.capture(end_s)
            last = self._last_frame
            while self.frames * self.period_s <= end_s + 1e-9 and last is not None:
                self._write(last)
                self.frames += 1
        elif self.opts.run_dir is not None:  # no frame due: the end as a key frame only
            frame = self._overlay(self._render(), end_s)
            self._keyframe(frame, end_s, "end")
        self._finish_encoder()
        self._renderer.close()
        for i, c in enumerate(self.chapters):
            nxt = self.chapters[i + 1]["start_s"] if i + 1 < len(self.chapters) else end_s
            c["start_s"] = round(c["start_s"], 4)
            c["end_s"] = round(max(nxt, c["start_s"] + 1e-3), 4)
        self._mux_metadata(end_s)
        info = {
            "path": str(self.opts.path),
            "frames": self.frames,
            "fps": self.opts.fps,
            "cameras": list(self.opts.cameras),
            "size": list(self.size),
            "duration_s": round(self.frames / self.opts.fps, 4),
            "chapters": self.chapters,
            "keyframes": self.keyframes,
            "render_wall_s": round(self.render_s, 3),
        }
        if self.opts.run_dir is not None:
            from costream_plan.safe_io import write_in_folder  # no link followed (#35)

            write_in_folder(self.opts.run_dir, "video.json", json.dumps(info, indent=1) + "\n")
        return info

    def abort(self) -> None:
        """Stop ffmpeg and drop the partial file (the run raised)."""
        with contextlib.suppress(OSError):  # ffmpeg may be gone already
            self._ffmpeg.stdin.close()
        self._ffmpeg.kill()
        self._ffmpeg.wait()
        self._log.close()
        self._renderer.close()
        self._tmp.unlink(missing_ok=True)

    # ---- internals --------------------------------------------------------------------------
    def _write(self, frame: np.ndarray) -> None:
        try:
            self._ffmpeg.stdin.write(frame.tobytes())
        except OSError:
            raise VideoError(f"ffmpeg stopped while encoding: {self._ffmpeg_log()}") from None

    def _ffmpeg_log(self) -> str:
        self._log.seek(0)
        return self._log.read().decode(errors="replace").strip()[-2000:]

    def _finish_encoder(self) -> None:
        self._ffmpeg.stdin.close()
        code = self._ffmpeg.wait()
        log = self._ffmpeg_log()
        self._log.close()
        if code != 0:
            raise VideoError(f"ffmpeg failed (exit {code}): {log}")

    def _send(self, frame: np.ndarray, now_s: float) -> None:
        frame = np.ascontiguousarray(frame)
        self._write(frame)
        self._last_frame = frame
        t_frame = self.frames * self.period_s
        self.frames += 1
        if self._key_reasons and self.opts.run_dir is not None:
            self._keyframe(frame, t_frame, "; ".join(self._key_reasons))
        self._key_reasons = []

    def _keyframe(self, frame: np.ndarray, t_s: float, why: str) -> None:
        from PIL import Image

        name = f"frames/{len(self.keyframes):03d}.jpg"
        img = Image.fromarray(frame)
        w, h = img.size
        img.resize((w // 2, h // 2)).save(self.opts.run_dir / name, quality=82)
        self.keyframes.append({"file": name, "t_s": round(t_s, 4), "why": why})

    def _overlay(self, img: np.ndarray, now_s: float) -> np.ndarray:
        from PIL import Image, ImageDraw

        im = Image.fromarray(img)
        d = ImageDraw.Draw(im, "RGBA")
        w, h = im.size
        tile_w = self.opts.tile[0]
        band = int(self._font.size * 1.7) if hasattr(self._font, "size") else 24
        d.rectangle([0, 0, w, band], fill=(0, 0, 0, 150))
        head = f"t = {now_s:7.3f} s   stage {self._stage_i}/{self.n_stages}: {self._stage}"
        d.text((8, band * 0.2), head, font=self._font, fill=(255, 255, 255))
        d.text((w - 8, band * 0.2), self.title, font=self._small, fill=(200, 200, 200), anchor="ra")
        self._recent = [e for e in self._recent if now_s - e[0] <= EVENT_SHOW_S]
        y = band + 4
        line = int(band * 0.8)
        for _t, text, colour in self._recent[-5:]:
            d.rectangle(
                [4, y, 12 + int(d.textlength(text, font=self._small)), y + line],
                fill=(0, 0, 0, 140),
            )
            d.text((8, y + 2), text, font=self._small, fill=colour)
            y += line + 2
        for i, cam in enumerate(self.opts.cameras):
            d.text(
                (i * tile_w + 8, h - line - 4),
                cam,
                font=self._small,
                fill=(255, 255, 255),
                stroke_width=2,
                stroke_fill=(0, 0, 0),
            )
        return np.asarray(im)

    def _mux_metadata(self, end_s: float) -> None:
        """Chapters (one per stage) and the events as metadata, by a stream copy."""

        def esc(s: str) -> str:
            for c in ("\\", "=", ";", "#", "\n"):
                s = s.replace(c, "\\" + c)
            return s

        lines = [";FFMETADATA1", f"title={esc(self.title)}"]
        lines.append("comment=" + esc("\n".join(self.events) or "no guard events"))
        for c in self.chapters:
            lines += [
                "[CHAPTER]",
                "TIMEBASE=1/1000",
                f"START={round(c['start_s'] * 1000)}",
                f"END={round(c['end_s'] * 1000)}",
                f"title={esc(c['title'])}",
            ]
        with tempfile.TemporaryDirectory() as tmp:
            meta = Path(tmp) / "chapters.txt"
            meta.write_text("\n".join(lines) + "\n")
            out = self.opts.path.with_name(f".{self.opts.path.stem}.muxing.mp4")
            cmd = [
                ffmpeg_exe(),
                "-v",
                "error",
                "-y",
                "-i",
                str(self._tmp),
                "-i",
                str(meta),
                "-map",
                "0",
                "-map_metadata",
                "1",
                "-map_chapters",
                "1",
                "-codec",
                "copy",
                "-movflags",
                "+faststart",
                str(out),
            ]
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if res.returncode != 0:  # keep the video without chapters rather than nothing
                os.replace(self._tmp, self.opts.path)
                return
            os.replace(out, self.opts.path)
            self._tmp.unlink(missing_ok=True)


def read_chapters(path: Path) -> list[dict[str, Any]]:
    """The chapters of an MP4 as ffmpeg reads them back: [{start_s, end_s, title}]."""
    import re

    res = subprocess.run(
        [ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True, text=True
    )
    out: list[dict[str, Any]] = []
    for m in re.finditer(
        r"Chapter #\d+:\d+: start (?P<a>[\d.]+), end (?P<b>[\d.]+)\s*\n\s*Metadata:\s*\n"
        r"\s*title\s*: (?P<t>[^\n]*)",
        res.stderr,
    ):
        out.append({"start_s": float(m["a"]), "end_s": float(m["b"]), "title": m["t"].strip()})
    return out
