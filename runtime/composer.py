"""The multi-rate SE(3) action composer (paper Sec. "Multi-Rate SE(3) Action Composer").

Every control tick::

    T_W_nom(t) = T_W_I · T_I_traj(t)                (Eq. 1: anchor the nominal motion)
    T_W_cmd(t) = T_W_nom(t) · ΔT_tac(t)             (Eq. 2: apply the tactile residual)

* the anchor ``T_W_I`` is latched for the stage (re-latched when re-grounded);
* the nominal motion ``T_I_traj`` is interpolated from the plan's samples;
* the residual ``ΔT_tac`` is the latest estimate, given as a correction of the TCP frame.

Before it is applied the residual is expressed in the stage's composition frame ``F``
(``task`` = I, ``tool`` = the TCP, ``world``), its twist ``ξ = log(ΔT_F)`` is projected on
the axes the composition spec gives the residual, clamped to the residual bounds
(translation norm, rotation norm), and mapped back to the TCP frame:
``ΔT_tcp = T_tcp_F · exp(clamp(P ξ)) · T_F_tcp``.

Missing or stale inputs apply the stage's fallback ``H``: anchor → ``hold_last`` (the last
valid anchor) or ``safe_stop``; motion → ``hold_pose`` (the last command) or ``safe_stop``;
residual → ``zero`` or ``hold_last``. The module is pure: no simulator, no robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from costream_compiler.motion.trajectory import SampledTrajectory
from costream_compiler.se3 import SE3, quat_wxyz_to_matrix


@dataclass(frozen=True)
class Stamped:
    """A value with the time (s) it was produced; ``value is None`` means missing."""

    value: SE3 | None
    stamp_s: float


@dataclass(frozen=True)
class Composed:
    """One tick of composition."""

    T_W_cmd: SE3
    T_W_nom: SE3
    residual_twist_F: np.ndarray  # the twist actually applied, in the composition frame
    fallbacks: tuple[str, ...]    # e.g. ("residual_stale->zero",)
    safe_stop: bool


class Composer:
    """Composes one stage's command from its anchor, nominal motion and residual."""

    def __init__(self, stage: dict[str, Any]) -> None:
        m = stage["motion"]
        self.trajectory = SampledTrajectory(np.asarray(m["t"]), np.asarray(m["pos"]),
                                            np.asarray(m["quat_wxyz"]))
        comp = stage["composition"]
        self.frame: str = comp["frame"]
        self.residual_mask = np.asarray(comp["residual_axes"], dtype=float)
        self.fallback: dict[str, str] = comp["fallback"]
        self.staleness_s: dict[str, float] = comp["staleness_s"]
        b = stage["bounds"]
        self.max_residual_m = float(b["residual_translation_m"])
        self.max_residual_rad = float(b["residual_rotation_rad"])
        self.T_tcp_tool = SE3.from_dict(stage["T_tool_tcp"]).inverse()
        self.last_anchor: SE3 = SE3.from_dict(stage["anchor"])
        self.last_residual_F = np.zeros(6)
        self.last_cmd: SE3 | None = None
        self._has_residual_axes = bool(self.residual_mask.any())
        self._zero6 = np.zeros(6)

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    def nominal_I(self, t_s: float) -> SE3:
        p, q = self.trajectory.sample(t_s)
        return SE3._fast(quat_wxyz_to_matrix(q), np.array(p, dtype=float))

    def _frame_in_tcp(self, T_W_nom: SE3, T_W_I: SE3) -> SE3:
        """``T_tcp_F``: the composition frame seen from the TCP (nominal)."""
        if self.frame == "task":
            return T_W_nom.inverse() @ T_W_I
        if self.frame == "tool":
            return self.T_tcp_tool
        return T_W_nom.inverse()

    def project(self, residual_tcp: SE3, T_tcp_F: SE3) -> np.ndarray:
        """Twist of the residual in F, projected on owned axes and clamped to the bounds."""
        dF = T_tcp_F.inverse() @ residual_tcp @ T_tcp_F
        xi = dF.log() * self.residual_mask
        n_t, n_r = math.sqrt(float(xi[:3] @ xi[:3])), math.sqrt(float(xi[3:] @ xi[3:]))
        if n_t > self.max_residual_m:
            xi[:3] *= self.max_residual_m / n_t
        if n_r > self.max_residual_rad:
            xi[3:] *= self.max_residual_rad / n_r
        return xi

    def compose(self, t_stage_s: float, now_s: float, anchor: Stamped,
                residual: Stamped | None) -> Composed:
        fallbacks: list[str] = []
        safe_stop = False
        # --- anchor: latched, with staleness ---------------------------------------------
        if anchor.value is None or now_s - anchor.stamp_s > self.staleness_s["anchor"]:
            if self.fallback["anchor"] == "safe_stop":
                safe_stop = True
            fallbacks.append("anchor_stale->" + self.fallback["anchor"])
            T_W_I = self.last_anchor
        else:
            T_W_I = anchor.value
            self.last_anchor = T_W_I
        # --- nominal motion -------------------------------------------------------------
        try:
            T_I_traj = self.nominal_I(t_stage_s)
            tr = T_I_traj.translation
            if not math.isfinite(tr[0] + tr[1] + tr[2]):
                raise ValueError("non-finite motion sample")
            T_W_nom = T_W_I @ T_I_traj
        except (ValueError, IndexError):
            fallbacks.append("motion_missing->" + self.fallback["motion"])
            safe_stop = safe_stop or self.fallback["motion"] == "safe_stop"
            T_W_nom = self.last_cmd if self.last_cmd is not None else T_W_I
        # --- residual ------------------------------------------------------------------
        if not self._has_residual_axes:
            xi = self._zero6
        elif residual is None or residual.value is None or (
                now_s - residual.stamp_s > self.staleness_s["residual"]):
            if residual is not None and self.residual_mask.any():
                fallbacks.append("residual_stale->" + self.fallback["residual"])
            xi = self.last_residual_F if self.fallback["residual"] == "hold_last" else np.zeros(6)
        else:
            T_tcp_F = self._frame_in_tcp(T_W_nom, T_W_I)
            xi = self.project(residual.value, T_tcp_F)
            self.last_residual_F = xi
        if safe_stop:
            xi = np.zeros(6)
        if xi is not self._zero6 and xi.any():
            T_tcp_F = self._frame_in_tcp(T_W_nom, T_W_I)
            T_W_cmd = T_W_nom @ (T_tcp_F @ SE3.exp(xi) @ T_tcp_F.inverse())
        else:
            T_W_cmd = T_W_nom
        if safe_stop and self.last_cmd is not None:
            T_W_cmd = self.last_cmd
        self.last_cmd = T_W_cmd
        return Composed(T_W_cmd, T_W_nom, xi, tuple(fallbacks), safe_stop)
