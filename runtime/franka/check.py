"""``costream robot-check HOST``: the first-connection check. It never moves the arm.

It connects to the arm and the hand, starts no motion and no control loop (only
``Robot::readOnce``, which any FCI client may call with the brakes closed or open), and
for ``--duration`` seconds prints, five times a second:

* the wrench the runtime would estimate at its TCP, in the runtime's convention (the
  wrench the environment applies to the robot: push the hand down and ``fz`` goes
  negative), from ``tau_ext_hat_filtered`` exactly as the run maps it
  (:func:`~costream_runtime.franka.backend.tau_ext_of`), and libfranka's own
  ``O_F_ext_hat_K`` beside it (the opposite sign, by its header);
* the hand's width (``Gripper::readOnce``), and the arm's joint positions;
* the period of the state stream as read here (a non-real-time PC shows it).

A user pushes the end effector by hand along a known direction and checks the sign and
the magnitude (a 1 kg mass hung from the hand reads ~9.8 N along -z), and that free
motion reads near zero (the admittance deadband must be above that).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from costream_runtime.franka.backend import tau_ext_of


def _wrench_at_tcp(model: Any, q: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
    """The executor's estimate ``F = (J^T)^+ tau_ext`` at the TCP (world axes)."""
    model.update(q, np.zeros(7))
    return np.linalg.lstsq(model.J_tcp.T, tau_ext, rcond=None)[0]


def robot_check(
    host: str,
    duration_s: float = 30.0,
    realtime: str = "ignore",
    gripper: bool = True,
    echo: Callable[[str], None] = print,
    print_every_s: float = 0.2,
) -> dict[str, Any]:
    """Read the arm (and hand) at ``host`` for ``duration_s``; returns what was seen
    (``wrench`` samples, ``width_m``, ``period_*``). Never commands a motion."""
    import pylibfranka as plf

    from costream_runtime.robot_model import RobotModel

    rt = {"enforce": plf.RealtimeConfig.kEnforce, "ignore": plf.RealtimeConfig.kIgnore}
    robot = plf.Robot(host, rt[realtime])
    hand = plf.Gripper(host) if gripper else None
    model = RobotModel.load()
    st = robot.read_once()
    F_T_EE = np.asarray(st.F_T_EE, dtype=float).reshape(4, 4).T
    echo(
        f"connected to {host}: robot mode {st.robot_mode}, EE frame F_T_EE translation "
        f"{np.round(F_T_EE[:3, 3], 4).tolist()} m (Desk's end effector); this command "
        "never moves the arm"
    )
    if hand is not None:
        hs = hand.read_once()
        echo(f"hand: width {hs.width * 1e3:.1f} mm of {hs.max_width * 1e3:.1f} mm")
    echo(
        "push the hand and watch the sign: the runtime's F is the wrench the environment "
        "applies to the robot (push down: fz < 0); libfranka's O_F_ext_hat_K is its opposite"
    )
    samples: list[np.ndarray] = []
    widths: list[float] = []
    periods: list[float] = []
    t_end = time.monotonic() + duration_s
    t_print = 0.0
    t_last = None
    while time.monotonic() < t_end:
        st = robot.read_once()
        now = time.perf_counter()
        if t_last is not None:
            periods.append(now - t_last)
        t_last = now
        if now - t_print < print_every_s:
            continue
        t_print = now
        q = np.asarray(st.q, dtype=float)
        F = _wrench_at_tcp(model, q, tau_ext_of(st))
        samples.append(F)
        width = float(hand.read_once().width) if hand is not None else float("nan")
        widths.append(width)
        p = np.asarray(periods[-200:]) * 1e3
        echo(
            f"F_tcp [N] {F[0]:+7.2f} {F[1]:+7.2f} {F[2]:+7.2f}  |f| {np.linalg.norm(F[:3]):6.2f}"
            f"  M [Nm] {F[3]:+6.2f} {F[4]:+6.2f} {F[5]:+6.2f}"
            f"  (libfranka O_F_ext_hat_K fz {st.O_F_ext_hat_K[2]:+7.2f})"
            f"  width {width * 1e3:5.1f} mm"
            f"  period median {np.median(p) if len(p) else float('nan'):.3f} ms"
            f" max {p.max() if len(p) else float('nan'):.3f} ms"
        )
    p = np.asarray(periods) * 1e3
    out = {
        "wrench": [f.round(3).tolist() for f in samples],
        "width_m": widths,
        "period_median_ms": round(float(np.median(p)), 4) if len(p) else None,
        "period_max_ms": round(float(p.max()), 4) if len(p) else None,
        "reads": len(periods) + 1,
    }
    echo(
        f"done: {out['reads']} states read, period median {out['period_median_ms']} ms, max "
        f"{out['period_max_ms']} ms; the arm was not moved"
    )
    return out
