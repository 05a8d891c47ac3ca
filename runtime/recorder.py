"""Run recorder: per-tick log, events and summary, written to a run folder.

Files: ``log.npz`` (arrays, one row per 1 ms tick), ``events.json``, ``summary.json``.
Log columns: ``t_s``, ``stage``, ``p_cmd`` (3), ``p_meas`` (3), ``rot_err`` (3, the
impedance controller's clipped rotation error, log(R_cmd R_meas^T)), ``wrench`` (6,
estimated F_ext, tared per stage),
``residual`` (6, applied residual twist in the composition frame), ``admittance`` (6),
``tau`` (7), ``gripper_width``, ``progress`` (tool along the task frame's z),
``wrench_F`` (6, the same wrench in the composition frame's axes: what the guards and the
force loop compare with their limits and targets).

``tactile`` (one row per tactile estimate the tick used, at 25 Hz), columns
:data:`TACTILE_COLUMNS`: the tick's time, the frame's capture time, whether the fit was
accepted and whether track was lost, the in-hand estimate ``D`` (the part's pose in the
sensor frame relative to its nominal reference: translation, m, and rotation vector, rad)
and the slip since the grasp (m, rad).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

COLUMNS = (
    ("t_s", 1),
    ("stage", 1),
    ("p_cmd", 3),
    ("p_meas", 3),
    ("rot_err", 3),
    ("wrench", 6),
    ("residual", 6),
    ("admittance", 6),
    ("tau", 7),
    ("gripper_width", 1),
    ("progress", 1),
    ("wrench_F", 6),
)
WIDTH = sum(n for _, n in COLUMNS)
TACTILE_COLUMNS: tuple[str, ...] = (
    "t_s", "stamp_s", "ok", "lost_track", "dx", "dy", "dz", "rx", "ry", "rz",
    "slip_m", "slip_rad",
)  # fmt: skip


class Recorder:
    def __init__(self, capacity: int = 120_000) -> None:
        self.buf = np.zeros((capacity, WIDTH))
        self.n = 0
        self.tactile_rows: list[list[float]] = []

    def tick_row(
        self,
        t_s: float,
        stage: int,
        values: np.ndarray,
        width: float,
        progress: float,
        wrench_F: np.ndarray | None = None,
    ) -> None:
        """One tick from the control tick's output: ``values`` holds the columns ``p_cmd``
        through ``tau`` in order (34 numbers); ``wrench_F`` the composition-frame wrench."""
        if self.n >= len(self.buf):
            self.buf = np.concatenate([self.buf, np.zeros_like(self.buf)])
        row = self.buf[self.n]
        row[0], row[1] = t_s, stage
        row[2:36] = values
        row[36] = width
        row[37] = progress
        if wrench_F is not None:
            row[38:44] = wrench_F
        self.n += 1

    def tactile(self, t_s: float, est: Any) -> None:
        """One tactile estimate (a :class:`~costream_runtime.reactive.SlipEstimate`) as the
        tick received it at ``t_s``."""
        D = est.D.log()  # [translation-ish twist, rotation vector]
        self.tactile_rows.append(
            [t_s, est.t_s, float(est.ok), float(est.lost_track),
             *est.D.translation.tolist(), *D[3:].tolist(), est.slip_m, est.slip_rad]
        )  # fmt: skip

    def arrays(self) -> dict[str, np.ndarray]:
        out, i = {}, 0
        data = self.buf[: self.n]
        for name, k in COLUMNS:
            out[name] = data[:, i] if k == 1 else data[:, i : i + k]
            i += k
        out["tactile"] = np.asarray(self.tactile_rows, dtype=float).reshape(
            -1, len(TACTILE_COLUMNS)
        )
        return out

    def write(self, out_dir: Path, events: list[dict[str, Any]], summary: dict[str, Any]) -> None:
        """Write the run folder through the safe writer (costream_plan.safe_io): each file
        atomic, no link inside the folder followed, the folder itself not a link."""
        import io

        from costream_plan.safe_io import ensure_output_folder, write_in_folder

        ensure_output_folder(out_dir, what="run folder")
        buf = io.BytesIO()
        np.savez_compressed(buf, **self.arrays())
        write_in_folder(out_dir, "log.npz", buf.getvalue(), what="run log")
        write_in_folder(out_dir, "events.json", json.dumps(events, indent=1) + "\n")
        summary_text = json.dumps(summary, indent=2, sort_keys=True) + "\n"
        write_in_folder(out_dir, "summary.json", summary_text, what="run summary")
