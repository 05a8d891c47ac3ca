"""Run recorder: per-tick log, events and summary, written to a run folder.

Files: ``log.npz`` (arrays, one row per 1 ms tick), ``events.json``, ``summary.json``.
Log columns: ``t_s``, ``stage``, ``p_cmd`` (3), ``p_meas`` (3), ``rot_err`` (3, the
impedance controller's clipped rotation error, log(R_cmd R_meas^T)), ``wrench`` (6,
estimated F_ext, tared per stage),
``residual`` (6, applied residual twist in the composition frame), ``admittance`` (6),
``tau`` (7), ``gripper_width``, ``progress`` (tool along the task frame's z).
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
)
WIDTH = sum(n for _, n in COLUMNS)


class Recorder:
    def __init__(self, capacity: int = 120_000) -> None:
        self.buf = np.zeros((capacity, WIDTH))
        self.n = 0

    def tick_row(
        self, t_s: float, stage: int, values: np.ndarray, width: float, progress: float
    ) -> None:
        """One tick from the control tick's output: ``values`` holds the columns ``p_cmd``
        through ``tau`` in order (34 numbers)."""
        if self.n >= len(self.buf):
            self.buf = np.concatenate([self.buf, np.zeros_like(self.buf)])
        row = self.buf[self.n]
        row[0], row[1] = t_s, stage
        row[2:36] = values
        row[36] = width
        row[37] = progress
        self.n += 1

    def arrays(self) -> dict[str, np.ndarray]:
        out, i = {}, 0
        data = self.buf[: self.n]
        for name, k in COLUMNS:
            out[name] = data[:, i] if k == 1 else data[:, i : i + k]
            i += k
        return out

    def write(self, out_dir: Path, events: list[dict[str, Any]], summary: dict[str, Any]) -> None:
        out_dir.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out_dir / "log.npz", **self.arrays())
        (out_dir / "events.json").write_text(json.dumps(events, indent=1) + "\n")
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
