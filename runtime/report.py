"""``costream report RUN_DIR``: the plots a person looks at after a run.

``force.png``: estimated contact force |F| and the progress-axis force against time;
``pose_error.png``: translation and rotation tracking error; both with stage boundaries
(dotted lines, labelled) and guard events (red for failures, green for successes).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def make_report(run_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    log_path = run_dir / "log.npz"
    if not log_path.is_file():
        raise FileNotFoundError(f"{log_path} not found (is {run_dir} a run folder?)")
    log = np.load(log_path)
    events = json.loads((run_dir / "events.json").read_text())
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
                    " " + ev["stage"],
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
