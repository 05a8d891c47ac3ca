"""The multi-rate SE(3) action composer (paper Sec. "Multi-Rate SE(3) Action Composer").

Every control tick::

    T_W_nom(t) = T_W_I · T_I_traj(t)                (Eq. 1: anchor the nominal motion)
    T_W_cmd(t) = T_W_nom(t) · ΔT_tac(t)             (Eq. 2: apply the tactile residual)

* the anchor ``T_W_I`` is latched for the stage (re-latched when re-grounded);
* the nominal motion ``T_I_traj`` is interpolated from the plan's samples;
* the residual ``ΔT_tac`` is the latest estimate, given as a correction of the TCP frame.

Before it is applied the residual is expressed along the axes of the stage's composition
frame ``F`` (``task`` = the axes of I, ``tool`` = the TCP's, ``world``), taken at the TCP:
``F`` has the composition frame's orientation and the TCP as origin, so the translation
part is how far the TCP moves and the rotation part turns about the TCP, whatever the
distance to I's origin. With ``ΔT_F = (R_Δ, t_Δ)`` and ``ξ = [t_Δ, log(R_Δ)]``, the
components on axes the composition spec does not give the residual are zeroed, the
translation and rotation norms are clamped to the residual bounds, and
``ΔT_tcp = T_tcp_F · (exp(ξ_rot), ξ_trans) · T_F_tcp`` with ``T_tcp_F = (R_tcp_F, 0)``.

Missing or stale inputs apply the stage's fallback ``H``: anchor → ``hold_last`` (the last
valid anchor) or ``safe_stop``; motion → ``hold_pose`` (the last nominal pose, the residual
still applied on it) or ``safe_stop``; residual → ``zero`` or ``hold_last``. The module is
pure: no simulator, no robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from costream_plan.model import Fallback, Stage, Staleness
from costream_plan.quat import qconj, qexp, qlog, qmul, qrotate
from costream_plan.se3 import SE3, quat_wxyz_to_matrix, so3_exp, so3_log
from costream_plan.trajectory import SampledTrajectory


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
    residual_twist_F: np.ndarray  # [t, log R] actually applied, composition-frame axes at the TCP
    fallbacks: tuple[str, ...]  # e.g. ("residual_stale->zero",)
    safe_stop: bool


def owned_motion(stage: Stage) -> tuple[np.ndarray, np.ndarray]:
    """The stage's nominal samples restricted to the axes its motion behavior owns.

    Ownership ``O^k`` gives each axis of the composition frame to the nominal motion, the
    tactile residual or the force loop. On an axis the motion does not own, the nominal
    motion holds its start: the tool's displacement from its start pose (translation and
    rotation vector, in the composition frame's axes: the task frame, the world, or the
    tool at the stage's start) is zeroed there, and the TCP samples are rebuilt from the
    projected tool poses. Returns TCP positions ``(N, 3)`` and quaternions ``(N, 4)`` in I.
    """
    pos = np.asarray(stage.motion.pos, dtype=float)
    quat = np.asarray(stage.motion.quat_wxyz, dtype=float)
    mask = np.asarray(stage.composition.owned.mask("motion"), dtype=bool)
    if mask.all() or len(pos) == 1:
        return pos, quat
    T_tcp_tool = stage.T_tool_tcp.to_se3().inverse()
    t_tcp_tool, q_tcp_tool = T_tcp_tool.translation, T_tcp_tool.quat_wxyz
    # tool poses in I
    p_tool = pos + qrotate(quat, np.broadcast_to(t_tcp_tool, pos.shape))
    q_tool = qmul(quat, np.broadcast_to(q_tcp_tool, quat.shape))
    frame = stage.composition.frame
    if frame == "task":
        R_I_F = np.eye(3)
    elif frame == "world":
        R_I_F = stage.anchor.to_se3().rotation.T
    else:  # the tool's axes at the stage's start
        R_I_F = quat_wxyz_to_matrix(q_tool[0])
    dp_F = (p_tool - p_tool[0]) @ R_I_F
    dp_F[:, ~mask[:3]] = 0.0
    w_F = qlog(qmul(q_tool, qconj(q_tool[0])[None, :])) @ R_I_F
    w_F[:, ~mask[3:]] = 0.0
    p_tool = p_tool[0] + dp_F @ R_I_F.T
    q_tool = qmul(qexp(w_F @ R_I_F.T), np.broadcast_to(q_tool[0], q_tool.shape))
    # back to the TCP: T_I_tcp = T_I_tool · T_tool_tcp
    q_tcp = qmul(q_tool, np.broadcast_to(qconj(q_tcp_tool), q_tool.shape))
    p_tcp = p_tool - qrotate(q_tcp, np.broadcast_to(t_tcp_tool, p_tool.shape))
    return p_tcp, q_tcp


class Composer:
    """Composes one stage's command from its anchor, nominal motion and residual."""

    def __init__(self, stage: Stage) -> None:
        pos, quat = owned_motion(stage)
        self.trajectory = SampledTrajectory(np.asarray(stage.motion.t), pos, quat)
        self._planned = self.trajectory  # the plan's samples (a tool correction starts here)
        comp = stage.composition
        self.frame: str = comp.frame
        self.residual_mask = np.asarray(comp.owned.mask("residual"), dtype=float)
        self.fallback: Fallback = comp.fallback
        self.staleness_s: Staleness = comp.staleness_s
        b = stage.bounds
        self.max_residual_m = float(b.residual_translation_m)
        self.max_residual_rad = float(b.residual_rotation_rad)
        self.T_tcp_tool = stage.T_tool_tcp.to_se3().inverse()
        self.last_anchor: SE3 = stage.anchor.to_se3()
        self.last_residual_F = np.zeros(6)
        self.last_cmd: SE3 | None = None
        self.last_nom: SE3 | None = None
        self._world_for: SE3 | None = None
        self._world: SampledTrajectory | None = None
        self._has_residual_axes = bool(self.residual_mask.any())
        rate = comp.residual_rate
        self._rate = (
            None if rate is None else (float(rate.translation_mps), float(rate.rotation_radps))
        )
        self._xi_applied = np.zeros(6)
        self._t_last: float | None = None
        self._zero6 = np.zeros(6)

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    def set_tool_correction(self, C: SE3, T_tcp_tool: SE3) -> None:
        """The held part is not where the plan believed it in the hand: every TCP sample
        becomes ``T_I_tcp(t) · C`` (``C = T_tcp_tool_planned · T_tcp_tool⁻¹``), so that the
        tool at its estimated in-hand pose ``T_tcp_tool`` follows the planned tool motion.
        Applied at a stage's start (before its first tick), never during it."""
        tr = self._planned
        pos = tr.pos + qrotate(tr.quat_wxyz, np.broadcast_to(C.translation, tr.pos.shape))
        quat = qmul(tr.quat_wxyz, np.broadcast_to(C.quat_wxyz, tr.quat_wxyz.shape))
        self.trajectory = SampledTrajectory(tr.times_s, pos, quat)
        self.T_tcp_tool = T_tcp_tool
        self._world = None
        self._world_for = None

    @property
    def residual_rate(self) -> tuple[float, float] | None:
        """Slew rates of the applied residual (m/s, rad/s), None when it is stepped."""
        return self._rate

    @property
    def has_residual_axes(self) -> bool:
        """Whether the composition admits a residual on any axis."""
        return self._has_residual_axes

    def world_trajectory(self, T_W_I: SE3) -> SampledTrajectory:
        """The nominal samples anchored in the world, ``T_W_I · T_I_traj(t_k)``.

        Interpolation commutes with a constant left factor (slerp and linear blending are
        both left-invariant), so anchoring the samples once per latched anchor and then
        interpolating is exactly Eq. 1 evaluated every tick — without a product per tick.
        """
        if self._world is None or self._world_for is not T_W_I:
            tr = self.trajectory
            R, t = T_W_I.rotation, T_W_I.translation
            pos = tr.pos @ R.T + t
            q0 = T_W_I.quat_wxyz
            quat = qmul(q0[None, :], tr.quat_wxyz)
            self._world = SampledTrajectory(tr.times_s, pos, quat)
            self._world_for = T_W_I
        return self._world

    def nominal_velocity_W(self, t_s: float) -> np.ndarray:
        """Feed-forward twist ``[v; w]`` of the anchored nominal motion (world axes)."""
        if self._world is None:
            return np.zeros(6)
        v, w = self._world.velocity(t_s)
        return np.concatenate([v, w])

    def nominal_I(self, t_s: float) -> SE3:
        p, q = self.trajectory.sample(t_s)
        return SE3._fast(quat_wxyz_to_matrix(q), np.array(p, dtype=float))

    def _frame_in_tcp(self, T_W_nom: SE3, T_W_I: SE3) -> SE3:
        """``T_tcp_F``: the composition frame's axes at the TCP, seen from the TCP (nominal)."""
        if self.frame == "task":
            R = T_W_nom.rotation.T @ T_W_I.rotation
        elif self.frame == "tool":
            R = self.T_tcp_tool.rotation
        else:
            R = T_W_nom.rotation.T.copy()
        return SE3._fast(R, np.zeros(3))

    def _slew(self, target: np.ndarray, now_s: float) -> np.ndarray:
        """Move the applied residual toward ``target`` at the calibrated rates (per tick)."""
        dt = 0.001 if self._t_last is None else max(0.0, now_s - self._t_last)
        self._t_last = now_s
        d = target - self._xi_applied
        out = self._xi_applied.copy()
        for sl, r in ((slice(0, 3), self._rate[0]), (slice(3, 6), self._rate[1])):
            n = math.sqrt(float(d[sl] @ d[sl]))
            step = r * dt
            out[sl] += d[sl] if n <= step else d[sl] * (step / n)
        self._xi_applied = out
        return out

    @staticmethod
    def _from_xi(xi: np.ndarray) -> SE3:
        return SE3._fast(so3_exp(xi[3:]), np.array(xi[:3], dtype=float))

    def project(self, residual_tcp: SE3, T_tcp_F: SE3) -> np.ndarray:
        """``[t, log R]`` of the residual in F, zeroed off the owned axes, clamped to bounds."""
        dF = T_tcp_F.inverse() @ residual_tcp @ T_tcp_F
        xi = np.concatenate([dF.translation, so3_log(dF.rotation)]) * self.residual_mask
        n_t, n_r = math.sqrt(float(xi[:3] @ xi[:3])), math.sqrt(float(xi[3:] @ xi[3:]))
        if n_t > self.max_residual_m:
            xi[:3] *= self.max_residual_m / n_t
        if n_r > self.max_residual_rad:
            xi[3:] *= self.max_residual_rad / n_r
        return xi

    def compose(
        self, t_stage_s: float, now_s: float, anchor: Stamped, residual: Stamped | None
    ) -> Composed:
        fallbacks: list[str] = []
        safe_stop = False
        # --- anchor: latched, with staleness ---------------------------------------------
        if anchor.value is None or now_s - anchor.stamp_s > self.staleness_s.anchor:
            if self.fallback.anchor == "safe_stop":
                safe_stop = True
            fallbacks.append("anchor_stale->" + self.fallback.anchor)
            T_W_I = self.last_anchor
        else:
            T_W_I = anchor.value
            self.last_anchor = T_W_I
        # --- nominal motion -------------------------------------------------------------
        try:
            p, q = self.world_trajectory(T_W_I).sample(t_stage_s)
            if not math.isfinite(p[0] + p[1] + p[2]):
                raise ValueError("non-finite motion sample")
            T_W_nom = SE3._fast(quat_wxyz_to_matrix(q), p)
        except (ValueError, IndexError):
            fallbacks.append("motion_missing->" + self.fallback.motion)
            safe_stop = safe_stop or self.fallback.motion == "safe_stop"
            # hold the last nominal pose (not the last command: a residual re-applied on top
            # of the last command every tick would drift by ΔT per tick)
            T_W_nom = self.last_nom if self.last_nom is not None else T_W_I
        # --- residual ------------------------------------------------------------------
        if not self._has_residual_axes:
            xi = self._zero6
        elif (
            residual is None
            or residual.value is None
            or (now_s - residual.stamp_s > self.staleness_s.residual)
        ):
            if residual is not None and self.residual_mask.any():
                fallbacks.append("residual_stale->" + self.fallback.residual)
            xi = self.last_residual_F if self.fallback.residual == "hold_last" else np.zeros(6)
        else:
            T_tcp_F = self._frame_in_tcp(T_W_nom, T_W_I)
            xi = self.project(residual.value, T_tcp_F)
            self.last_residual_F = xi
        if safe_stop:
            xi = np.zeros(6)
        elif self._rate is not None:
            xi = self._slew(xi, now_s)
        if xi is not self._zero6 and xi.any():
            T_tcp_F = self._frame_in_tcp(T_W_nom, T_W_I)
            T_W_cmd = T_W_nom @ (T_tcp_F @ self._from_xi(xi) @ T_tcp_F.inverse())
        else:
            T_W_cmd = T_W_nom
        if safe_stop and self.last_cmd is not None:
            T_W_cmd = self.last_cmd
        self.last_cmd = T_W_cmd
        self.last_nom = T_W_nom
        return Composed(T_W_cmd, T_W_nom, xi, tuple(fallbacks), safe_stop)
