"""``costream report RUN_DIR``: the plots a person looks at after a run.

``force.png``: estimated contact force |F| and the progress-axis force against time;
``pose_error.png``: translation and rotation tracking error; both with stage boundaries
(dotted lines, labelled) and guard events (red for failures, green for successes).
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

#: Largest run log read (a 10 min run is ~20 MB compressed).
MAX_LOG_BYTES = 500_000_000
MAX_EVENTS_BYTES = 50_000_000
#: Log columns the plots read, with their widths (1: a vector of ticks).
_NEEDED = {"t_s": 1, "wrench": 6, "p_cmd": 3, "p_meas": 3, "rot_err": 3}


class RunFolderError(ValueError):
    """RUN_DIR is not a readable run folder (missing, truncated or corrupt files)."""


def load_run(run_dir: Path) -> tuple[dict[str, np.ndarray], list[dict[str, Any]]]:
    """The log arrays and events of a run folder, checked, or a clear RunFolderError."""
    from costream_plan.safe_io import SafeIOError, read_bytes_file, read_text_file

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        what = "does not exist" if not run_dir.exists() else "is not a folder"
        raise RunFolderError(f"{run_dir} {what}; give a run folder written by costream run --out")
    log_path, events_path = run_dir / "log.npz", run_dir / "events.json"
    if not log_path.exists() and not events_path.exists():
        raise RunFolderError(
            f"{run_dir} is not a run folder (no log.npz or events.json; "
            "write one with costream run --out)"
        )
    try:
        raw = read_bytes_file(log_path, what="run log", max_bytes=MAX_LOG_BYTES)
        text = read_text_file(events_path, what="event list", max_bytes=MAX_EVENTS_BYTES)
    except SafeIOError as e:
        raise RunFolderError(str(e)) from None
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            log = {k: np.asarray(npz[k]) for k in _NEEDED if k in npz.files}
    except Exception as e:  # numpy/zipfile raise many types for a damaged archive
        raise RunFolderError(
            f"{log_path}: truncated or corrupt run log ({type(e).__name__}: {e})"
        ) from None
    missing = [k for k in _NEEDED if k not in log]
    if missing:
        raise RunFolderError(f"{log_path}: run log lacks {', '.join(missing)}")
    n = len(log["t_s"])
    for k, width in _NEEDED.items():
        a = log[k]
        want = (n,) if width == 1 else (n, width)
        if a.shape != want or not np.issubdtype(a.dtype, np.number):
            raise RunFolderError(
                f"{log_path}: column {k} has shape {a.shape} {a.dtype}, expected {want} numbers"
            )
    try:
        events = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as e:
        raise RunFolderError(f"{events_path}: not valid JSON ({e})") from None
    if not isinstance(events, list) or not all(
        isinstance(ev, dict)
        and isinstance(ev.get("kind"), str)
        and isinstance(ev.get("t_s"), int | float)
        and math.isfinite(ev["t_s"])
        and isinstance(ev.get("stage", ""), str)
        for ev in events
    ):
        raise RunFolderError(f"{events_path}: expected a list of events with kind, t_s and stage")
    return log, events


def make_report(run_dir: Path) -> list[Path]:
    """Write force.png and pose_error.png into ``run_dir`` (RunFolderError if unreadable)."""
    from costream_plan.safe_io import SafeIOError, check_output_path

    run_dir = Path(run_dir)
    log, events = load_run(run_dir)
    try:
        for name in ("force.png", "pose_error.png"):
            check_output_path(run_dir / name, what="plot")
    except SafeIOError as e:
        raise RunFolderError(str(e)) from None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = log["t_s"]
    F = log["wrench"]
    err_m = np.linalg.norm(log["p_cmd"] - log["p_meas"], axis=1)
    err_deg = np.degrees(np.linalg.norm(log["rot_err"], axis=1))

    def decorate(ax) -> None:  # type: ignore[no-untyped-def]
        for ev in events:
            if ev["kind"] == "stage_start":
                ax.axvline(ev["t_s"], color="0.6", ls=":", lw=0.8)
                ax.text(
                    ev["t_s"],
                    1.0,
                    " " + ev.get("stage", ""),
                    transform=ax.get_xaxis_transform(),
                    rotation=90,
                    va="top",
                    ha="left",
                    fontsize=7,
                    color="0.3",
                )
            elif ev["kind"] in ("failure", "safe_stop", "recovery"):
                ax.axvline(ev["t_s"], color="tab:red", lw=1.0)
            elif ev["kind"] == "success":
                ax.axvline(ev["t_s"], color="tab:green", lw=0.6, alpha=0.5)
        ax.grid(alpha=0.3)

    def two_panels(name: str, title: str, top: tuple, bottom: tuple) -> Path:
        """One PNG: two stacked time series (values, y label, colour) with stage marks."""
        fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
        for a, (values, ylabel, color) in zip(ax, (top, bottom), strict=True):
            a.plot(t, values, lw=0.8, color=color)
            a.set_ylabel(ylabel)
            decorate(a)
        ax[1].set_xlabel("time (s)")
        fig.suptitle(title)
        fig.tight_layout()
        path = run_dir / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path

    out = [
        two_panels(
            "force.png",
            "Estimated external wrench (from joint torques), tared per stage",
            (np.linalg.norm(F[:, :3], axis=1), "|F_ext| (N)", "tab:blue"),
            (np.linalg.norm(F[:, 3:], axis=1), "|M_ext| (Nm)", "tab:orange"),
        ),
        two_panels(
            "pose_error.png",
            "Pose error |T_cmd - T_measured| (commanded vs measured TCP)",
            (err_m * 1000, "translation error (mm)", "tab:blue"),
            (err_deg, "rotation error (deg)", "tab:purple"),
        ),
    ]
    return out
