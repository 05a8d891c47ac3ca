"""One stage's 1 kHz control tick: wrench estimate, composer, admittance, impedance, safety.

Per tick the executor calls :meth:`StageTick.sense` (``F_ext = (J^T)^+ tau_ext``, low-pass)
and :meth:`StageTick.step`::

    T_W_cmd = T_W_I · T_I_traj(t) · ΔT_tac          (composer.py: residual in F at the TCP)
    T_cmd   = admittance correction of T_W_cmd       (controllers.Admittance, axes of F)
    tau     = Cartesian impedance toward T_cmd       (controllers.CartesianImpedance)
    tau     = torque safety (rate limit, saturation) (controllers.TorqueSafety)

and reads the results from :attr:`StageTick.out` (layout :data:`OUT_FIELDS`: the
recorder's columns first, then what the guards need).

Two implementations compute the same numbers:

* :class:`PythonTick` — the reference, made of the small pure modules ``composer.py`` and
  ``controllers.py`` (each tested on its own against hand-computed values);
* :class:`CompiledTick` — the same arithmetic in C (``runtime/_tick.c``, built at install
  time), configured from those same Python objects so that the plan is read in one place.
  ``tests/runtime/test_tick.py`` checks it against :class:`PythonTick` tick by tick.

:func:`make_tick` picks the compiled tick when it is built (``COSTREAM_TICK=python``
selects the reference).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from costream_plan.model import Stage
from costream_plan.se3 import SE3
from costream_runtime.composer import Composer, Stamped
from costream_runtime.controllers import (
    Admittance,
    CartesianImpedance,
    TorqueSafety,
    TrackingIntegral,
    jjt_inverse,
    nullspace_projector,
    wrench_from_tau_ext,
)

try:  # built by `pip install` (setup.py); optional
    from costream_runtime import _tick
except ImportError:  # pragma: no cover - exercised only without a C compiler
    _tick = None

WRENCH_FILTER_ALPHA = 0.05  # first-order low-pass at 1 kHz (~8 Hz cut-off)

#: ``StageTick.out``: (name, size) in order; the first 34 values are the recorder's columns
#: ``p_cmd .. tau``. ``_tick.c`` defines the same layout (checked by the tests).
OUT_FIELDS: tuple[tuple[str, int], ...] = (
    ("p_cmd", 3),  # commanded TCP position (after admittance)
    ("p_meas", 3),  # measured TCP position
    ("rot_err", 3),  # the impedance's clipped rotation error log(R_cmd R^T)
    ("F_rel", 6),  # filtered wrench estimate minus the stage-start tare, world axes
    ("xi", 6),  # residual twist applied, composition frame at the TCP
    ("adm", 6),  # admittance correction, composition frame
    ("tau", 7),  # safe joint torque command (gravity included)
    ("F_F", 6),  # F_rel in the composition frame's axes
    ("progress", 1),  # measured tool position along the task frame's z
    ("lag", 1),  # nominal tool progress minus measured progress
    ("pose_err", 1),  # |p_nom - p|
    ("fmag", 1),  # |F_rel[:3]|
    ("p_nom", 3),  # nominal TCP position
    ("R_cmd", 9),  # commanded TCP rotation (row-major)
    ("R_nom", 9),  # nominal TCP rotation (row-major)
    ("saturated", 1),  # 1 when torque safety limited this tick's command
    ("joint_margin", 1),  # distance of the nearest joint to its limit, rad
    ("integral", 6),  # the tracking integral's wrench after this tick, world axes
)
OUT_INDEX: dict[str, tuple[int, int]] = {}
_o = 0
for _name, _n in OUT_FIELDS:
    OUT_INDEX[_name] = (_o, _n)
    _o += _n
OUT_SIZE = _o
LOG_COLUMNS = 34  # out[:34] is the recorder row from p_cmd to tau

_FRAME_MODE = {"task": 0, "tool": 1, "world": 2}
#: the implementations :func:`make_tick` can build
TICK_KINDS: tuple[str, ...] = ("compiled", "python")


def compiled_available() -> bool:
    """Whether the compiled tick was built at install time."""
    return _tick is not None


class StageTick:
    """Common state and the interface of both implementations (one object per stage)."""

    kind = "abstract"

    def __init__(
        self,
        stage: Stage,
        safety: TorqueSafety,
        F_filt: np.ndarray,
        dt_s: float,
        ablate_admittance: bool = False,
        q_limits: tuple[np.ndarray, np.ndarray] | None = None,
        integral_W: np.ndarray | None = None,
    ) -> None:
        T_W_I = stage.anchor.to_se3()
        inf = np.full(7, np.inf)
        self.q_min, self.q_max = (-inf, inf) if q_limits is None else q_limits
        self.frame = stage.composition.frame
        # the composition frame's axes; a tool frame's are measured at the stage's start
        R_W_F = T_W_I.rotation if self.frame == "task" else np.eye(3)
        self.composer = Composer(stage)
        self.impedance = CartesianImpedance(stage.controller)
        self.impedance.set_gain_frame(R_W_F)
        self.admittance = Admittance(stage.controller, stage.composition.owned, dt_s)
        if ablate_admittance:
            self.admittance.active = False
        adm = self.admittance
        self.integrator = TrackingIntegral(stage.controller, dt_s, adm.axes if adm.active else None)
        self.safety = safety
        self.F_filt = F_filt  # carried across stages (the executor's array)
        #: the tracking integral's wrench, world axes: carried across stages like F_filt
        self.integral_W = np.zeros(6) if integral_W is None else integral_W
        self.F_bias = np.zeros(6)
        self.dt = dt_s
        self.T_tcp_tool = stage.T_tool_tcp.to_se3().inverse()
        #: the tool's offset in the TCP frame that measured progress uses: the in-hand
        #: estimate, moved by the tactile estimate of slip since (set_measured_tool)
        self.t_tool_meas = self.T_tcp_tool.translation.copy()
        self.out = np.zeros(OUT_SIZE)
        self.safe_stop = False  # the composer's fallback asked for a safe stop this tick
        for name, (o, n) in OUT_INDEX.items():
            setattr(self, name, self.out[o : o + n])
        self._set_frames(T_W_I, R_W_F)
        self.composer.world_trajectory(T_W_I)

    def _set_frames(self, T_W_I: SE3, R_W_F: np.ndarray) -> None:
        self.T_W_I = T_W_I
        self.R_W_F = np.array(R_W_F, dtype=float)
        self.z_I = T_W_I.rotation[:, 2].copy()
        self.p_W_I = T_W_I.translation
        self.A_F_W = np.zeros((6, 6))
        self.A_F_W[:3, :3] = self.A_F_W[3:, 3:] = self.R_W_F.T

    # ---- the interface ----------------------------------------------------------------
    def begin(self, R_W_tcp: np.ndarray) -> None:
        """At the stage's first tick: take over the carried state (wrench filter, last safe
        torque); a ``tool`` composition frame takes the measured TCP axes ``R_W_tcp``.

        Everything else is built before the run, so a stage change costs no control tick.
        """
        raise NotImplementedError

    def sense(self, J: np.ndarray, tau_ext: np.ndarray) -> bool:
        """Estimate the external wrench from joint torques and low-pass it. A non-finite
        estimate (a broken torque sample) is dropped and the filter holds: returns False."""
        raise NotImplementedError

    def tare(self) -> None:
        """Take the current filtered wrench as this stage's zero (payload, model error)."""
        raise NotImplementedError

    def step(
        self,
        model: Any,
        q: np.ndarray,
        dq: np.ndarray,
        t_motion_s: float,
        now_s: float,
        anchor: Stamped,
        residual: Stamped | None,
        backing: bool,
    ) -> None:
        """Compose the command and compute the safe torque into :attr:`out`."""
        raise NotImplementedError

    def set_anchor(self, T_W_I: SE3, R_W_F: np.ndarray) -> None:
        """A re-grounded anchor: re-anchor the nominal motion (and the gains in task frame)."""
        raise NotImplementedError

    def reset_admittance(self) -> None:
        raise NotImplementedError

    def hold_integral(self) -> None:
        """The tracking integral holds its wrench for the rest of the stage: the fingers
        are closing on a part, and an arm still creeping onto its goal would drag the part
        it grips (a card standing on the table, gripped while the arm rose 0.5 mm, jolted
        on the table at 13-60 N). Where the arm stands when the fingers close is what the
        in-hand estimate measures."""
        self.integrator.freeze_n = -1.0  # every force magnitude exceeds it: never integrates

    def set_tool_estimate(self, T_tcp_tool: SE3, C: SE3) -> None:
        """The held tool's estimated in-hand pose (measured at the grasp): the nominal motion
        is re-targeted (see :meth:`Composer.set_tool_correction`) and progress is measured
        on the estimated tool. Call before the stage's first tick."""
        self.composer.set_tool_correction(C, T_tcp_tool)
        self.T_tcp_tool = T_tcp_tool
        self.t_tool_meas = T_tcp_tool.translation.copy()
        self.set_anchor(self.T_W_I, self.R_W_F)

    def set_measured_tool(self, t_tcp_tool_m: np.ndarray) -> None:
        """Where the held tool is in the TCP frame now (the tactile estimate of the part's
        slip since the grasp applied to the in-hand estimate): progress and the depth guard
        measure the part where it is, not where it was grasped. The nominal's progress
        (and so the lag) keeps the estimate the motion was re-targeted on."""
        self.t_tool_meas[:] = t_tcp_tool_m

    def finish(self) -> None:
        """Write the carried state (wrench filter, last safe torque) back for the next stage."""

    # ---- shared helpers -----------------------------------------------------------------
    def T_cmd(self) -> SE3:
        return SE3(self.R_cmd.reshape(3, 3), self.p_cmd)

    def T_nom(self) -> SE3:
        return SE3(self.R_nom.reshape(3, 3), self.p_nom)


class PythonTick(StageTick):
    """The reference tick, made of composer.py and controllers.py."""

    kind = "python"

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.JJt_inv = np.eye(6)

    def begin(self, R_W_tcp: np.ndarray) -> None:
        if self.frame == "tool":
            self.set_anchor(self.T_W_I, R_W_tcp)

    def sense(self, J: np.ndarray, tau_ext: np.ndarray) -> bool:
        self.JJt_inv = jjt_inverse(J)
        F = wrench_from_tau_ext(J, tau_ext, self.JJt_inv)
        if not math.isfinite(float(F.sum())):
            return False
        self.F_filt += WRENCH_FILTER_ALPHA * (F - self.F_filt)
        return True

    def tare(self) -> None:
        self.F_bias = self.F_filt.copy()

    def step(self, model, q, dq, t_motion_s, now_s, anchor, residual, backing) -> None:
        comp, out = self.composer, self.out
        F_rel = self.F_filt - self.F_bias
        F_F = self.A_F_W @ F_rel
        composed = comp.compose(t_motion_s, now_s, anchor, residual)
        x = self.admittance.step(F_F)
        T_cmd = Admittance.apply(composed.T_W_cmd, x, self.R_W_F)
        v_cmd = comp.nominal_velocity_W(t_motion_s)
        if backing:
            v_cmd = -v_cmd
        T = model.T_W_tcp
        J = model.J_tcp
        N = nullspace_projector(J, self.JJt_inv)
        e = self.impedance.pose_error(T_cmd, T)
        fmag = math.sqrt(float(F_rel[:3] @ F_rel[:3]))
        self.integrator.step(self.integral_W, e, fmag, self.R_W_F)
        tau = self.impedance.torque(
            T_cmd, T, J, q, dq, model.nle, v_cmd, self.JJt_inv, N, e=e, F_add_W=self.integral_W
        )
        g = model.gravity
        tau_safe = self.safety(tau - g, g)
        Tn = composed.T_W_nom
        t_tool = self.T_tcp_tool.translation
        progress = float(self.z_I @ (T.translation + T.rotation @ self.t_tool_meas - self.p_W_I))
        nominal = float(self.z_I @ (Tn.translation + Tn.rotation @ t_tool - self.p_W_I))
        self.p_cmd[:] = T_cmd.translation
        self.p_meas[:] = T.translation
        self.rot_err[:] = self.impedance.last_error[3:]
        self.F_rel[:] = F_rel
        self.xi[:] = composed.residual_twist_F
        self.adm[:] = x
        self.tau[:] = tau_safe
        self.F_F[:] = F_F
        out[OUT_INDEX["progress"][0]] = progress
        out[OUT_INDEX["lag"][0]] = nominal - progress
        d = Tn.translation - T.translation
        out[OUT_INDEX["pose_err"][0]] = math.sqrt(float(d @ d))
        out[OUT_INDEX["fmag"][0]] = fmag
        self.p_nom[:] = Tn.translation
        self.R_cmd[:] = T_cmd.rotation.ravel()
        self.R_nom[:] = Tn.rotation.ravel()
        out[OUT_INDEX["saturated"][0]] = float(self.safety.saturated)
        out[OUT_INDEX["joint_margin"][0]] = float(np.minimum(q - self.q_min, self.q_max - q).min())
        self.integral[:] = self.integral_W
        self.safe_stop = composed.safe_stop

    def set_anchor(self, T_W_I: SE3, R_W_F: np.ndarray) -> None:
        self._set_frames(T_W_I, R_W_F)
        self.impedance.set_gain_frame(self.R_W_F)
        self.composer.world_trajectory(T_W_I)

    def reset_admittance(self) -> None:
        self.admittance.reset()


class CompiledTick(StageTick):
    """The same tick in C (``_tick.Kernel``), configured from the reference objects."""

    kind = "compiled"

    def __init__(self, *args: Any, **kw: Any) -> None:
        if _tick is None:
            raise RuntimeError("the compiled tick is not built (reinstall with a C compiler)")
        super().__init__(*args, **kw)
        lay = _tick.LAYOUT
        if {k: tuple(v) for k, v in lay["out"].items()} != OUT_INDEX:
            raise RuntimeError("costream_runtime._tick is out of date: rebuild it (pip install)")
        self._lp, self._ls = lay["params"], lay["state"]
        self.P = np.zeros(sum(n for _, n in self._lp.values()))
        self.S = np.zeros(sum(n for _, n in self._ls.values()))
        self.kernel = _tick.Kernel(self.P, self.S, self.out)
        comp, imp, adm, safety = self.composer, self.impedance, self.admittance, self.safety
        self._p("q_ns", imp.q_ns)
        self._p("clip_m", imp.clip_m)
        self._p("clip_rad", imp.clip_rad)
        self._p("k_ns", imp.k_ns)
        self._p("d_ns", imp.d_ns)
        self._p("frame_mode", _FRAME_MODE[comp.frame])
        self._p("R_tcp_tool", comp.T_tcp_tool.rotation)
        self._p("t_tcp_tool", self.T_tcp_tool.translation)
        self._p("t_tool_meas", self.t_tool_meas)
        self._p("res_mask", comp.residual_mask)
        self._p("res_max_m", comp.max_residual_m)
        self._p("res_max_rad", comp.max_residual_rad)
        rate = comp.residual_rate
        self._p("rate_t", -1.0 if rate is None else rate[0])
        self._p("rate_r", -1.0 if rate is None else rate[1])
        self._p("adm_active", float(adm.active))
        self._p("adm_axes", adm.axes.astype(float))
        self._p("adm_inv_m", adm.inverse_mass)
        self._p("adm_D", adm.Dm)
        self._p("adm_K", adm.Km)
        self._p("adm_xmax", adm.max_corr)
        self._p("adm_Ft", adm.F_target)
        self._p("adm_db", adm.deadband)
        self._p("dt", self.dt)
        self._p("tau_max", safety.tau_max)
        self._p("dtau_max", safety.dtau_max)
        self._p("alpha", WRENCH_FILTER_ALPHA)
        self._p("q_min", self.q_min)
        self._p("q_max", self.q_max)
        self._p("int_gain", self.integrator.gain)
        self._p("int_max", self.integrator.max)
        self._p("int_freeze", self.integrator.freeze_n)
        self._s("t_last", math.nan)
        self._load_anchor()
        # the residual stream's staleness and fallbacks (decided here, applied in C)
        self._stale_res = float(comp.staleness_s.residual)
        self._stale_anchor = float(comp.staleness_s.anchor)
        self._res_hold = comp.fallback.residual == "hold_last"
        self._anchor_stop = comp.fallback.anchor == "safe_stop"
        self._has_axes = comp.has_residual_axes
        self._res_value: SE3 | None = None
        self._get_F_filt = self._sv("F_filt")

    def _p(self, name: str, value: Any) -> None:
        o, n = self._lp[name]
        self.P[o : o + n] = np.asarray(value, dtype=float).ravel()

    def _s(self, name: str, value: Any) -> None:
        o, n = self._ls[name]
        self.S[o : o + n] = np.asarray(value, dtype=float).ravel()

    def _sv(self, name: str) -> np.ndarray:
        o, n = self._ls[name]
        return self.S[o : o + n]

    def _load_anchor(self) -> None:
        self._load_gains()
        self._p("R_I", self.T_W_I.rotation)
        self._p("R_W_F", self.R_W_F)
        self._p("z_I", self.z_I)
        self._p("p_W_I", self.p_W_I)
        a = self.composer.world_trajectory(self.T_W_I).segment_arrays()
        self.kernel.set_trajectory(
            *(a[k] for k in ("times", "pos", "quat", "inv_dt", "dp", "theta", "a_coef", "v", "w"))
        )

    def begin(self, R_W_tcp: np.ndarray) -> None:
        if self.frame == "tool":
            self._set_frames(self.T_W_I, R_W_tcp)
            self.impedance.set_gain_frame(self.R_W_F)
            self._load_gains()
            self._p("R_W_F", self.R_W_F)
        self._s("F_filt", self.F_filt)
        self._s("last_user", self.safety.last_user)
        self._s("int_W", self.integral_W)

    def _load_gains(self) -> None:
        K_W, D_W = self.impedance.gains_world
        self._p("KW", K_W)
        self._p("DW", D_W)

    def sense(self, J: np.ndarray, tau_ext: np.ndarray) -> bool:
        return self.kernel.sense(J, tau_ext)

    def tare(self) -> None:
        self._s("F_bias", self._get_F_filt)

    def step(self, model, q, dq, t_motion_s, now_s, anchor, residual, backing) -> None:
        safe_stop = self._anchor_stop and (
            anchor.value is None or now_s - anchor.stamp_s > self._stale_anchor
        )
        if safe_stop:
            mode = _tick.RES_SAFE_STOP
        elif not self._has_axes:
            mode = _tick.RES_ZERO
        elif (
            residual is None or residual.value is None or now_s - residual.stamp_s > self._stale_res
        ):
            mode = _tick.RES_HOLD if self._res_hold else _tick.RES_ZERO
        else:
            if residual.value is not self._res_value:
                self._res_value = residual.value
                self._s("res_R", residual.value.rotation)
                self._s("res_t", residual.value.translation)
            mode = _tick.RES_PROJECT
        R, p, J, nle, g = model.raw_terms()
        self.kernel.step(q, dq, R, p, J, nle, g, t_motion_s, now_s, mode, backing)
        self.safe_stop = safe_stop

    def set_anchor(self, T_W_I: SE3, R_W_F: np.ndarray) -> None:
        self._set_frames(T_W_I, R_W_F)
        self.impedance.set_gain_frame(self.R_W_F)
        self._load_anchor()

    def set_tool_estimate(self, T_tcp_tool: SE3, C: SE3) -> None:
        self._p("R_tcp_tool", T_tcp_tool.rotation)
        self._p("t_tcp_tool", T_tcp_tool.translation)
        super().set_tool_estimate(T_tcp_tool, C)
        self._p("t_tool_meas", self.t_tool_meas)

    def set_measured_tool(self, t_tcp_tool_m: np.ndarray) -> None:
        super().set_measured_tool(t_tcp_tool_m)
        self._p("t_tool_meas", self.t_tool_meas)

    def reset_admittance(self) -> None:
        self._sv("adm_x")[:] = 0.0
        self._sv("adm_v")[:] = 0.0

    def hold_integral(self) -> None:
        super().hold_integral()
        self._p("int_freeze", self.integrator.freeze_n)

    def finish(self) -> None:
        self.F_filt[:] = self._get_F_filt
        self.safety.last_user = self._sv("last_user").copy()
        self.integral_W[:] = self._sv("int_W")


def make_tick(*args: Any, kind: str | None = None, **kw: Any) -> StageTick:
    """The compiled tick when built, else the reference (``COSTREAM_TICK=python|compiled``)."""
    kind = kind or os.environ.get("COSTREAM_TICK") or ("compiled" if _tick else "python")
    if kind == "compiled":
        return CompiledTick(*args, **kw)
    if kind == "python":
        return PythonTick(*args, **kw)
    raise ValueError(f"unknown tick kind {kind!r}: valid are {', '.join(map(repr, TICK_KINDS))}")
