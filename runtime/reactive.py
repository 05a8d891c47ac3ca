"""The reactive behavior's tactile residual (paper, Appendix "Reactive behavior").

At 25 Hz the GelSight Mini's normal map is tracked with NormalFlow against the reference
of the *nominal* in-hand pose (paper, Appendix: "aligns the current tactile normal map to
the nominal-pose reference"): when the grasp closes, the frame the sensor would show with
the part where the plan believes it is held is rendered from the part's model, and the
observed frame is registered against it. The estimate ``D`` is then the object's pose
relative to its nominal in-hand pose (``T_s_obj_now = D · T_s_obj_nominal``): the grasp's
own offset (a part grasped where perception mis-placed it) and any slip since. When the
registration is not accepted (the offset lies beyond the tracker's basin, or its quality
check rejects the fit), the observed frame itself becomes the reference, ``D`` starts at
the identity and measures slip only; ``grasp_note`` says why. The slip guard always sees
the motion since the grasp (``D · D_grasp⁻¹``), not the grasp's offset. The residual is
the end-effector motion that cancels ``D``, as a correction of the TCP frame::

    ΔT_tac = T_tcp_s · D⁻¹ · T_tcp_s⁻¹

so that ``T_W_tcp ΔT_tac T_tcp_s D T_s_obj_ref = T_W_tcp T_tcp_s T_s_obj_ref``: the object
returns to its nominal world pose. The composer then projects it on the owned axes and
bounds it. The sensor itself is an input of arrays; :class:`SimTactileSource` renders
those arrays from the simulated contact geometry (real hardware supplies them instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.tactile import (
    NormalFlowTracker,
    TactileFrame,
    object_motion_from_contact,
    render,
)
from costream_runtime.tactile.surface import texture_from_surface

TACTILE_RATE_HZ = 25.0
_IDENTITY = SE3.identity()


@dataclass(frozen=True)
class SlipEstimate:
    t_s: float
    D: SE3  # object pose in the sensor frame relative to the reference's (nominal) pose
    residual_tcp: SE3  # ΔT_tac, a correction of the TCP frame
    ok: bool
    lost_track: bool
    #: ``D`` when the grasp closed (its in-hand offset from the nominal pose)
    D_grasp: SE3 = _IDENTITY

    @property
    def slip(self) -> SE3:
        """The object's motion in the sensor frame since the grasp closed."""
        return self.D @ self.D_grasp.inverse()

    @property
    def slip_m(self) -> float:
        return float(np.linalg.norm(self.slip.translation))

    @property
    def slip_rad(self) -> float:
        return float(np.linalg.norm(self.slip.log()[3:]))


def tactile_shape(backend: Any, obj: dict[str, Any]) -> Any:
    """The held object's shape as the simulated GelSight sees it.

    Its geometry is the simulated world's (every geom of the object's body, at its pose
    in the body frame); its relief is exactly the plan's ``surface`` entry (absent:
    smooth). Nothing depends on the object's class or name.

    Raises:
        ValueError: on a geom type or relief the renderer cannot draw.
    """
    texture = texture_from_surface(obj.get("surface"), f"scene.objects[{obj['id']!r}].surface")
    return backend.tactile_shape(obj["id"], texture)


class SimTactileSource:
    """Renders GelSight Mini frames from the simulated contact (sim-only).

    The object lies at its true pose in the pad frame and is pressed into the gel by the
    gripper's true squeeze force (the indentation follows from the gel model).
    """

    def __init__(
        self, backend: Any, object_id: str, shape: Any, seed: int, noise_std: float = 0.01
    ) -> None:
        self.backend, self.object_id, self.shape = backend, object_id, shape
        self.rng = np.random.default_rng(seed + 7919)
        self.noise_std = noise_std

    def __getstate__(self) -> dict[str, Any]:
        """A worker's copy renders but cannot capture: the simulator stays behind."""
        return self.__dict__ | {"backend": None}

    def capture(self) -> tuple[SE3, float]:
        """The world state a frame is drawn from: ``(T_pad_obj, grip_force_n)``."""
        return self.backend.true_T_pad_object(self.object_id), self.backend.true_grip_force_n()

    def draw(self, state: tuple[SE3, float], t_s: float) -> TactileFrame:
        """Render the frame of a captured state (touches no simulator data)."""
        T, force_n = state
        return render(
            self.shape, T, grip_force_n=force_n, noise_std=self.noise_std, rng=self.rng, t_s=t_s
        )

    def predict(self, T_sensor_obj: SE3, indentation_m: float) -> TactileFrame:
        """The noise-free frame the part's model gives at ``T_sensor_obj`` (the nominal
        reference); on hardware the same prediction comes from the plan's geometry."""
        return render(self.shape, T_sensor_obj, indentation_m=indentation_m, noise_std=0.0)

    def frame(self, t_s: float) -> TactileFrame:
        return self.draw(self.capture(), t_s)

    def T_tcp_sensor(self) -> SE3:
        """Sensor (pad) pose in the TCP frame: robot kinematics at the current width."""
        T_W_obj = self.backend.true_object_pose(self.object_id)
        T_W_pad = T_W_obj @ self.backend.true_T_pad_object(self.object_id).inverse()
        return self.backend.true_T_W_tcp().inverse() @ T_W_pad


class TactileResidual:
    """NormalFlow slip tracking and the residual that cancels it, at 25 Hz (inline).

    :meth:`update` captures and processes a frame on the caller's thread;
    :class:`costream_runtime.async_estimator.AsyncTactileResidual` runs :meth:`process`
    on a worker (a process, or a thread) instead. ``unavailable`` says why no residual
    can run ("" while one can): no contact at the reference, or a contact without
    trackable relief.
    """

    def __init__(self, source: SimTactileSource) -> None:
        self.source = source
        self.tracker = NormalFlowTracker(seed=0)
        self.period_s = 1.0 / TACTILE_RATE_HZ
        self.next_t_s = 0.0
        self.T_tcp_s: SE3 | None = None
        self.indentation_m = 0.0
        self.last: SlipEstimate | None = None
        self.unavailable = ""
        self._init: SE3 | None = None
        self._last_D = SE3.identity()  # the worker's own copy (process may run off-thread)
        self._D_grasp = SE3.identity()
        #: the part of ``D`` the residual no longer cancels: the grasp's offset once
        #: :meth:`take_grasp_offset` has moved it into the in-hand estimate
        self._D_taken = SE3.identity()
        self._offset_measured = False
        #: how the grasp's in-hand offset was measured, or why it was not ("" before one)
        self.grasp_note = ""

    def set_reference(self, t_s: float, T_tcp_obj_nominal: SE3 | None = None) -> bool:
        """Take the reference when the grasp has closed.

        With ``T_tcp_obj_nominal`` (the plan's in-hand pose of the part) the reference is
        the frame predicted at that pose, and the observed frame is registered against it
        (the grasp's in-hand offset); if that registration is not accepted, or without a
        nominal pose, the observed contact is the reference.

        False (with the reason in ``unavailable``) when there is no contact to track or
        the contact offers no trackable relief; the stage then runs without a residual.
        """
        state = self.source.capture()
        f = self.source.draw(state, t_s)
        self.T_tcp_s = None
        try:
            if not f.mask.any():
                raise ValueError("the pad does not touch the object")
            self.tracker.set_reference(f.normal, f.depth, f.mask)
        except ValueError as e:
            self.unavailable = f"no tactile reference at t={t_s:.3f} s: {e}"
            return False
        self.unavailable = self.tracker.untrackable_reason
        if self.unavailable:
            return False
        self.indentation_m = f.indentation_m
        self.T_tcp_s = self.source.T_tcp_sensor()
        self._init = None
        self._D_grasp = SE3.identity()
        self._D_taken = SE3.identity()
        self._offset_measured = False
        self.grasp_note = "no nominal in-hand pose given: slip is tracked from the grasp"
        if T_tcp_obj_nominal is not None:
            self.grasp_note = self._register_nominal(f, state[0], T_tcp_obj_nominal)
        self._last_D = self._D_grasp
        self.next_t_s = t_s + self.period_s
        self.last = SlipEstimate(
            t_s, self._D_grasp, self._residual(self._D_grasp), True, False, self._D_grasp
        )
        return True

    def _register_nominal(self, f: TactileFrame, T_s_obj: SE3, T_tcp_obj_nominal: SE3) -> str:
        """Make the nominal-pose prediction the reference if the observed frame registers
        against it; returns what happened (the observed frame stays the reference if not).

        Along the pad normal the part is where the fingers hold it (both pads touch it),
        so the prediction takes the observed distance of the part from the pad; the
        other five coordinates are the plan's.
        """
        assert self.T_tcp_s is not None
        T_s_nom = self.T_tcp_s.inverse() @ T_tcp_obj_nominal
        T_s_nom = SE3(T_s_nom.rotation, [*T_s_nom.translation[:2], T_s_obj.translation[2]])
        nom = self.source.predict(T_s_nom, self.indentation_m)
        trial = NormalFlowTracker(seed=0)
        try:
            if not nom.mask.any():
                raise ValueError("the part's model does not touch the pad at the nominal pose")
            trial.set_reference(nom.normal, nom.depth, nom.mask, noise_from=(f.normal, f.mask))
        except ValueError as e:
            return f"in-hand offset not measured ({e}): slip is tracked from the grasp"
        if trial.untrackable_reason:
            return f"in-hand offset not measured ({trial.untrackable_reason})"
        r = trial.estimate(f.normal, f.depth, f.mask)
        if not r.ok:
            why = r.reason or ("contact lost" if r.lost_track else "did not converge")
            return f"in-hand offset not measured (registration not accepted: {why})"
        self.tracker = trial
        self._init = r.T_ref_cur
        self._offset_measured = True
        self._D_grasp = self._motion(r.T_ref_cur)
        t = self._D_grasp.translation * 1e3
        ang = float(np.degrees(np.linalg.norm(self._D_grasp.log()[3:])))
        return (
            f"in-hand offset from the nominal pose measured: [{t[0]:+.2f}, {t[1]:+.2f}] mm "
            f"in the pad plane, {ang:.2f} deg"
        )

    def take_grasp_offset(self) -> SE3 | None:
        """Hand the grasp's measured in-hand offset over to the in-hand estimate.

        Returns the correction ``C`` of the part's in-hand pose in the TCP frame
        (``T_tcp_obj = C · T_tcp_obj_nominal``), or None when no offset was measured
        (no nominal pose, or its registration was not accepted). From then on the
        residual cancels only the motion since the grasp (``D · D_grasp⁻¹``): the offset
        is corrected by re-targeting the stages' tool, along every axis, rather than by
        the residual, which a stage's composition projects on its owned axes and bounds
        (an insertion does not own its depth axis, so a part held 2 mm lower than
        believed would bottom in its cavity).

        The directions the contact cannot observe (along a straight edge, round a smooth
        rod) stay at the nominal pose: the tracker keeps them at its starting guess.
        """
        if self.T_tcp_s is None or not self._offset_measured:
            return None
        self._D_taken = self._D_grasp
        if self.last is not None:
            self.last = SlipEstimate(
                self.last.t_s,
                self.last.D,
                _IDENTITY,
                self.last.ok,
                self.last.lost_track,
                self._D_grasp,
            )
        return self.T_tcp_s @ self._D_grasp @ self.T_tcp_s.inverse()

    def adopt_processing_state(self, worker_copy: TactileResidual) -> None:
        """Take back what :meth:`process` advanced on a worker's copy of this estimator:
        the renderer's noise generator, the tracker, its warm start and last motion."""
        self.source.rng = worker_copy.source.rng
        self.tracker = worker_copy.tracker
        self._init = worker_copy._init
        self._last_D = worker_copy._last_D

    def _motion(self, T_ref_cur: SE3) -> SE3:
        """The object's motion ``D`` from a contact motion (pad-normal part dropped)."""
        # Along the pad normal the part cannot slip (the finger is there): a change of
        # t_z is the gel compressing as the grip and contact forces change, not motion.
        T_contact = SE3(T_ref_cur.rotation, T_ref_cur.translation * [1.0, 1.0, 0.0])
        return object_motion_from_contact(T_contact, self.indentation_m)

    def _residual(self, D: SE3) -> SE3:
        assert self.T_tcp_s is not None
        return self.T_tcp_s @ D.inverse() @ self.T_tcp_s.inverse()

    def due(self, t_s: float) -> bool:
        return self.T_tcp_s is not None and t_s + 1e-9 >= self.next_t_s

    def update(self, t_s: float) -> SlipEstimate:
        """Capture a frame now and process it (the inline estimator)."""
        assert self.T_tcp_s is not None
        self.next_t_s += self.period_s
        est = self.process(self.source.capture(), t_s)
        self.last = est
        return est

    def process(self, state: tuple[SE3, float], t_s: float) -> SlipEstimate:
        """Render the captured world state and track it; reads no simulator data.

        A fit the tracker rejects is reported (``ok`` False) but never warm-starts the
        next one.
        """
        assert self.T_tcp_s is not None
        f = self.source.draw(state, t_s)
        g = self._D_grasp
        if not f.mask.any():
            return SlipEstimate(t_s, self._last_D, SE3.identity(), False, True, g)
        r = self.tracker.estimate(f.normal, f.depth, f.mask, init=self._init)
        if r.lost_track:
            return SlipEstimate(t_s, self._last_D, SE3.identity(), False, True, g)
        if not r.rejected:
            self._init = r.T_ref_cur
        D = self._motion(r.T_ref_cur)
        self._last_D = D
        return SlipEstimate(t_s, D, self._residual(D @ self._D_taken.inverse()), r.ok, False, g)
