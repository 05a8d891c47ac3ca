"""The tactile residual on hardware: a GelSight Mini tracked in its own process.

pylibfranka holds Python's GIL in ``readOnce`` (and while a gripper call blocks), so a
tracker thread beside the 1 kHz loop would run only between ticks and then delay them.
The estimator therefore runs in a child process (``python -m
costream_runtime.franka.tactile SHM SOURCE CAL``), as the hand does
(:mod:`costream_runtime.franka.gripper`):

* it reads frames through :class:`~costream_runtime.tactile.gelsight_video.
  GelSightVideoSource` (a device: as the camera delivers them; a recording: paced at its
  own frame rate, as a live sensor would deliver it), learns the no-contact background
  from the first frames, and at 25 Hz (at most) runs the same NormalFlow tracking as the
  simulation (:meth:`costream_runtime.reactive.TactileResidual.process`: the contact
  motion, its pad-normal part dropped, as the object's motion ``D``) against a reference
  taken when the parent asks (the grasp has closed): the first frame captured at or after
  the request;
* it publishes each estimate through shared memory under a sequence counter (a seqlock:
  odd while it writes): ``D`` (rotation and translation), the frame's capture time on
  ``CLOCK_MONOTONIC`` (one clock for every process of the machine), ``ok``,
  ``lost_track``, which reference it belongs to, the frame's own stream time and the
  tracking time;
* notes (ready, the reference taken or refused and why, the end of a recording, errors)
  go to the parent as JSON lines on stdout; requests come as JSON lines on stdin.

The parent side, :class:`HardwareTactileResidual`, has the executor's reactive interface
(that of :class:`~costream_runtime.reactive.TactileResidual`): ``due`` is one read of the
sequence counter per tick; on a new value it copies 21 floats out of the shared block (a
torn read is retried at most twice, never waited for). The residual is
``ΔT_tac = T_tcp_s · D⁻¹ · T_tcp_s⁻¹``, stamped with the frame's capture time moved onto
the loop's clock (``t_s - (now_mono - t_capture_mono)``), so the composer's staleness
rule (``staleness_s.residual``) sees the estimate's real age. A child that has stopped
(killed, a recording ended, the camera unplugged) publishes nothing new: the last residual
ages past the staleness limit and the stage's residual fallback (``zero`` /
``hold_last``) takes over; the loop never waits.

On hardware the reference is the observed frame when the grasp closes: there is no
rendering of the part's nominal in-hand pose, so the grasp's own offset is not measured
(``take_grasp_offset`` returns None) and ``D`` is the slip since the grasp. The pad pose
in the TCP frame, ``T_tcp_s``, is :func:`T_tcp_pad` at the hand's measured width.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from multiprocessing import shared_memory
from pathlib import Path
from typing import Any

import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.franka.child import child_preexec
from costream_runtime.franka.gripper import stop_child
from costream_runtime.reactive import TACTILE_RATE_HZ, SlipEstimate

__all__ = ["HardwareTactileResidual", "T_tcp_pad", "TactileProcessError", "check_tactile_source"]

# The shared block: float64 slots; slot 0 is the sequence counter (odd while writing).
_SEQ, _T_CAP, _OK, _LOST, _EPOCH, _T_STREAM, _COMPUTE, _FRAMES = range(8)
_R = slice(8, 17)  # D's rotation, row-major
_P = slice(17, 20)  # D's translation (m)
_HEARTBEAT = 20  # monotonic time of the child's last frame (published or not)
_N = 21
_IDENTITY = SE3.identity()


class TactileProcessError(RuntimeError):
    """The tactile process could not start (the source or the calibration is unusable)."""


def T_tcp_pad(width_m: float, cal: Any) -> SE3:
    """The gel's pose (sensor frame ``s``) in the TCP frame of the Franka Hand at opening
    ``width_m``.

    The fingers move symmetrically along the TCP's y axis (the left finger toward +y;
    ``franka_description`` ``franka_hand.xacro``: both finger joints at the same height,
    axes +y and -y) and libfranka's width is the distance between their inner faces, so
    the left finger's inner face is at ``y = width/2``. The sensor frame has its z axis
    out of the gel toward the part (across the opening), x along the TCP's x and y along
    the TCP's z (the image's columns and rows), turned by ``pad_yaw_deg`` about the gel
    normal::

        T_tcp_s = Trans(0, σ (width/2 - pad_inset_m), pad_height_m) · Rx(σ 90°) · Rz(yaw)

    with ``σ = +1`` for the left finger, ``-1`` for the right (``cal``: a
    :class:`~costream_runtime.tactile.gelsight_video.GelSightCalibration`).
    """
    sg = 1.0 if cal.pad_finger == "left" else -1.0
    c, s = math.cos(math.radians(cal.pad_yaw_deg)), math.sin(math.radians(cal.pad_yaw_deg))
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -sg], [0.0, sg, 0.0]])  # Rx(σ 90°)
    t = [0.0, sg * (0.5 * float(width_m) - cal.pad_inset_m), cal.pad_height_m]
    return SE3(Rx @ Rz, t)


def _is_device(source: str) -> bool:
    return source.isdigit() or source.startswith("/dev/")


def check_tactile_source(source: str, calibration: Path | None) -> Any:
    """Everything decidable before anything starts: the source exists, the calibration
    loads. Returns the calibration; raises ValueError naming the option."""
    from costream_runtime.tactile.gelsight_video import CalibrationError, GelSightCalibration

    if not str(source).strip():
        raise ValueError("--tactile: empty source; give a device index, /dev/videoN or a video")
    if calibration is None:
        raise ValueError(
            "--tactile needs --tactile-calibration FILE (the GelSight's photometric "
            "calibration and pad mount; see runtime/tactile/gelsight_video.py)"
        )
    if not str(source).isdigit() and not Path(source).exists():
        raise ValueError(f"--tactile: {source}: no such device or video file")
    if not Path(calibration).is_file():
        raise ValueError(f"--tactile-calibration: {calibration}: no such file")
    try:
        return GelSightCalibration.load(Path(calibration))
    except CalibrationError as e:
        raise ValueError(f"--tactile-calibration: {e}") from None


# ---- the child process ------------------------------------------------------------------
class _FrameSource:
    """The decoded frame as the tracker's source (``TactileResidual`` draws from it)."""

    frame: Any = None

    def capture(self) -> Any:
        return self.frame

    def draw(self, state: Any, t_s: float) -> Any:
        return state

    def T_tcp_sensor(self) -> SE3:
        return _IDENTITY  # the parent composes the residual with the pad pose


def _child(shm_name: str, source: str, cal_path: str) -> int:  # pragma: no cover - child
    import select

    from costream_runtime.reactive import TactileResidual
    from costream_runtime.tactile.gelsight_video import GelSightCalibration, GelSightVideoSource
    from costream_runtime.tactile.normalflow import NormalFlowTracker

    out = sys.stdout

    def say(*msg: Any) -> None:
        out.write(json.dumps(msg) + "\n")
        out.flush()

    _normal_scheduling()  # (already so when started by HardwareTactileResidual)
    shm = shared_memory.SharedMemory(name=shm_name)
    with contextlib.suppress(Exception):  # the parent owns the block (Python < 3.13 would
        from multiprocessing import resource_tracker  # unlink it when this process ends)

        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
    buf = np.ndarray((_N,), dtype=np.float64, buffer=shm.buf)
    try:
        cal = GelSightCalibration.load(Path(cal_path))
        src = GelSightVideoSource(source, cal)
    except Exception as e:
        say("error", f"{type(e).__name__}: {e}")
        return 1
    live = _is_device(source)
    period = 1.0 / TACTILE_RATE_HZ
    frame_dt = 1.0 / src.fps
    fs = _FrameSource()
    tracker: TactileResidual | None = None
    epoch = 0
    want: tuple[int, float] | None = None  # a reference request: (epoch, monotonic time)
    t_play0: float | None = None
    n_frames = 0
    next_proc = 0.0
    stdin = sys.stdin
    ready = False

    def publish(t_cap: float, t_stream: float, D: SE3, ok: bool, lost: bool, dt: float) -> None:
        buf[_SEQ] += 1.0  # odd: writing
        buf[_T_CAP], buf[_OK], buf[_LOST] = t_cap, float(ok), float(lost)
        buf[_EPOCH], buf[_T_STREAM], buf[_COMPUTE] = float(epoch), t_stream, dt
        buf[_FRAMES] = float(n_frames)
        buf[_R] = D.rotation.ravel()
        buf[_P] = D.translation
        buf[_SEQ] += 1.0  # even: consistent

    while True:
        while select.select([stdin], [], [], 0)[0]:
            line = stdin.readline()
            if not line or line.strip() == "null":
                return 0
            msg = json.loads(line)
            if msg[0] == "reference":
                want, tracker = (int(msg[1]), float(msg[2])), None
        r = src.read()
        if r is None:
            say("end", f"end of the recording after {src.n_read} frames")
            return 0
        rgb, t_stream = r
        if live:
            t_cap = time.monotonic()
        else:  # a recording plays as a live sensor: frame i leaves at t0 + i / fps
            if t_play0 is None:
                t_play0 = time.monotonic()
            t_cap = t_play0 + (src.n_read - 1) * frame_dt
            wait = t_cap - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            elif wait < -frame_dt:
                continue  # behind (tracking took longer than a frame): skip, as a camera would
        buf[_HEARTBEAT] = t_cap
        if src.decoder.learning():
            src.decoder.add_background(rgb)
            if not src.decoder.learning():
                ready = True
                say("ready", src.fps)
            continue
        if not ready:
            ready = True
            say("ready", src.fps)
        if want is not None and t_cap >= want[1]:  # the first frame since the request
            t0 = time.perf_counter()
            fs.frame = src.decoder.decode(rgb, t_stream)
            epoch, want = want[0], None
            tracker = TactileResidual(fs)
            tracker.tracker = NormalFlowTracker(seed=0, mm_per_pixel=cal.mm_per_pixel)
            if tracker.set_reference(t_stream):
                n_frames += 1
                say("reference", epoch, t_cap, "")
                publish(t_cap, t_stream, _IDENTITY, True, False, time.perf_counter() - t0)
            else:
                say("reference", epoch, t_cap, tracker.unavailable)
                tracker = None
            next_proc = t_cap + period
            continue
        # at most 25 Hz, on a fixed grid (a 30 fps camera gives 4 frames of 5)
        if next_proc and t_cap < next_proc - 0.25 * period:
            continue
        on_grid = next_proc and t_cap - next_proc < period
        next_proc = next_proc + period if on_grid else t_cap + period
        if tracker is None:
            continue
        t0 = time.perf_counter()
        est = tracker.process(src.decoder.decode(rgb, t_stream), t_stream)
        n_frames += 1
        publish(t_cap, t_stream, est.D, est.ok, est.lost_track, time.perf_counter() - t0)


# ---- the parent side --------------------------------------------------------------------
def _normal_scheduling() -> None:
    """In the forked child before it runs Python: the control loop may run under
    SCHED_FIFO (libfranka's real-time mode, ``chrt`` in the tests), which a child inherits;
    the tracker takes the normal policy so that it can never preempt the loop."""
    with contextlib.suppress(AttributeError, OSError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


class HardwareTactileResidual:
    """The executor's tactile residual fed by the tactile process (see the module text).

    Args:
        source: a device index (``"0"``), ``/dev/videoN`` or a video file.
        calibration: the GelSight calibration file (photometric model and pad mount).
        width_m: the hand's measured opening now (``FrankaHand.width_m``), read when the
            reference is taken to place the pad (:func:`T_tcp_pad`).
        clock: the monotonic clock the child stamps its frames with (CLOCK_MONOTONIC).
        ready_timeout_s: how long :meth:`start` waits for the source and its background.
    """

    def __init__(
        self,
        source: str,
        calibration: Path,
        width_m: Callable[[], float],
        clock: Callable[[], float] = time.monotonic,
        ready_timeout_s: float = 15.0,
    ) -> None:
        from costream_runtime.tactile.gelsight_video import GelSightCalibration

        self.source, self.calibration_path = str(source), Path(calibration)
        self.cal = GelSightCalibration.load(self.calibration_path)
        self.width_m, self.clock = width_m, clock
        self.period_s = 1.0 / TACTILE_RATE_HZ
        self.next_t_s = 0.0  # set by the executor at a stage's start; frames come on their own
        self.T_tcp_s: SE3 | None = None
        self.last: SlipEstimate | None = None
        self.unavailable = ""
        self.grasp_note = ""
        self.error: str | None = None
        self.ended = ""  # the recording's end, when it ended
        self.fps = 0.0
        #: estimates handed to the loop, torn reads retried, and stale ones skipped
        self.received = 0
        self.torn = 0
        self.ages_s: list[float] = []  # each received estimate's age when the loop took it
        self.stream_t_s: list[float] = []  # and its frame's time in the stream
        self._pending: SlipEstimate | None = None
        self._T_s_tcp = _IDENTITY
        self._epoch = 0
        self._seen = 0.0
        self._ref_answer: dict[int, str] = {}
        self._shm = shared_memory.SharedMemory(create=True, size=_N * 8)
        self._buf = np.ndarray((_N,), dtype=np.float64, buffer=self._shm.buf)
        self._buf[:] = 0.0
        self._copy = np.zeros(_N)
        self._proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "costream_runtime.franka.tactile",
                self._shm.name,
                self.source,
                str(self.calibration_path),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
            preexec_fn=child_preexec,  # normal scheduler, Ctrl-C the parent's, ends with it
        )
        self._ready = threading.Event()
        self._closing = False
        self._reader = threading.Thread(target=self._read_notes, daemon=True)
        self._reader.start()
        t_end = time.monotonic() + ready_timeout_s
        while not self._ready.is_set():
            if self.error or self._proc.poll() is not None or time.monotonic() > t_end:
                why = self.error or self.ended or "no frames in time"
                self.close()
                raise TactileProcessError(f"--tactile {self.source}: {why}")
            self._ready.wait(0.02)

    @property
    def pid(self) -> int:
        return self._proc.pid

    def alive(self) -> bool:
        return self._proc.poll() is None

    def _read_notes(self) -> None:
        for line in self._proc.stdout:  # blocks in os.read: the GIL is free meanwhile
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if msg[0] == "ready":
                self.fps = float(msg[1])
                self._ready.set()
            elif msg[0] == "reference":
                self._ref_answer[int(msg[1])] = str(msg[3])
                if msg[3] and int(msg[1]) == self._epoch:
                    self.unavailable = f"no tactile reference: {msg[3]}"
            elif msg[0] == "end":
                self.ended = str(msg[1])
            elif msg[0] == "error":
                self.error = self.error or str(msg[1])
        if self.T_tcp_s is not None and not self.unavailable and not self._closing:
            self.unavailable = "the tactile process has stopped: " + (
                self.error or self.ended or "no reason given"
            )

    # ---- the executor's interface ---------------------------------------------------------
    def set_reference(self, t_s: float, T_tcp_obj_nominal: SE3 | None = None) -> bool:
        """Ask the process for a reference: the first frame captured from now on (the
        grasp has closed). Never waits; False when the process has gone."""
        self.T_tcp_s = None
        if not self.alive():
            self.unavailable = "the tactile process has stopped: " + (
                self.error or self.ended or "no reason given"
            )
            return False
        self._epoch += 1
        try:
            self._proc.stdin.write(json.dumps(["reference", self._epoch, self.clock()]) + "\n")
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            self.unavailable = "the tactile process has gone"
            return False
        self.unavailable = ""
        self.T_tcp_s = T_tcp_pad(self.width_m(), self.cal)
        self._T_s_tcp = self.T_tcp_s.inverse()
        self.grasp_note = (
            "hardware: the reference is the observed frame when the grasp closed (no "
            "prediction of the nominal in-hand pose): slip is tracked from the grasp; pad at "
            f"width {self.width_m() * 1e3:.1f} mm"
        )
        self.last = SlipEstimate(t_s, _IDENTITY, _IDENTITY, True, False, _IDENTITY)
        return True

    def take_grasp_offset(self) -> SE3 | None:
        """None: no nominal-pose prediction on hardware, so no grasp offset is measured."""
        return None

    def due(self, t_s: float) -> bool:
        """A new estimate of the current reference has been published: one read of the
        shared counter per tick; on a new one, the seqlock copy of the block (a torn read
        is retried twice, then left to the next tick: never a wait)."""
        if self.T_tcp_s is None or self._buf[_SEQ] == self._seen:
            return False
        b, c = self._buf, self._copy
        for _ in range(3):
            s1 = b[_SEQ]
            if s1 % 2.0:
                continue
            np.copyto(c, b)
            if b[_SEQ] == s1:
                break
        else:
            self.torn += 1
            return False
        self._seen = c[_SEQ]
        if c[_EPOCH] != self._epoch:
            return False  # an estimate against an older reference
        age = self.clock() - c[_T_CAP]
        D = SE3._fast(c[_R].reshape(3, 3).copy(), c[_P].copy())
        ok = bool(c[_OK])
        residual = self.T_tcp_s @ D.inverse() @ self._T_s_tcp if ok else _IDENTITY
        # the capture time on the loop's clock: the staleness rule sees the real age
        self._pending = SlipEstimate(
            t_s - max(age, 0.0), D, residual, ok, bool(c[_LOST]), _IDENTITY
        )
        self.received += 1
        if len(self.ages_s) < 100_000:
            self.ages_s.append(age)
            self.stream_t_s.append(float(c[_T_STREAM]))
        return True

    def update(self, t_s: float) -> SlipEstimate:
        """The estimate :meth:`due` found (residual ``T_tcp_s · D⁻¹ · T_tcp_s⁻¹``)."""
        est = self._pending
        assert est is not None
        self.last = est
        return est

    # ---- figures and ending ---------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """What the process did: frames tracked, estimates the loop took and their age."""
        a = np.asarray(self.ages_s) * 1e3
        out: dict[str, Any] = {
            "tactile_source": self.source,
            "tactile_frames": int(self._buf[_FRAMES]),
            "tactile_estimates": self.received,
            "tactile_torn_reads": self.torn,
            "tactile_last_compute_ms": round(float(self._buf[_COMPUTE]) * 1e3, 2),
        }
        if len(a):
            out |= {
                "tactile_age_median_ms": round(float(np.median(a)), 2),
                "tactile_age_max_ms": round(float(a.max()), 2),
            }
        if self.error:
            out["tactile_error"] = self.error
        if self.ended:
            out["tactile_end"] = self.ended
        return out

    def close(self) -> None:
        """Stop the process (asked, then killed after 3 s) and free the shared block (its
        last figures stay readable)."""
        self._closing = True
        stop_child(self._proc, self._reader, 3.0)
        with contextlib.suppress(Exception):
            self._buf = self._buf.copy()  # drop the view before the block goes
            self._shm.close()
            self._shm.unlink()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(_child(sys.argv[1], sys.argv[2], sys.argv[3]))
