"""The MuJoCo Franka Panda backend: the :class:`~costream_runtime.backend.Backend` in simulation.

Each :meth:`MujocoBackend.apply` clamps the command to the actuator ranges, sets the controls
and calls ``mujoco.mj_step`` once (dt = 1 ms). The sensed torques of the following
:meth:`MujocoBackend.read` are computed from that step's quantities (all evaluated by the
step's ``mj_forward`` at the state it started from):

    tau_J   = (qfrc_actuator + qfrc_jointfriction)[arm]                         (+ noise)
    tau_ext = (M(q) qacc + qfrc_bias − qfrc_passive − tau_J)[arm]                (+ noise)

i.e. the external generalized force is recovered by inverse dynamics of the robot's own
motion (``mujoco.mj_mulM`` with ``data.qacc`` and the bias forces ``C dq + g``), like
Franka's model-based ``tau_ext_hat_filtered``. The joint torque sensors sit on the link
side of each joint, as the Franka's do: they measure the torque the drive passes on to the
link, its joint friction (MuJoCo ``frictionloss``, the constraint rows of type
``mjCNSTR_FRICTION_DOF`` at the arm's own joints) already taken off, so that friction
slows the arm but is not mistaken for an external wrench. Contact forces themselves
(contact rows of ``efc_force``, ``mj_contactForce``) are never read. It equals
``J^T F_ext`` for the wrench ``F_ext`` the world applies to the robot, with a one-tick lag.
Gaussian noise of ``torque_noise_std_Nm`` from a generator seeded with ``seed`` is added to
both, so the same scene and seed give identical trajectories.

The gripper is a force-limited position servo on the opening width (``panda_gripper``),
driven by :class:`~costream_runtime.sim.franka_hand.SimFrankaHand` with the real hand's
semantics and limits: the command's :class:`~costream_runtime.gripper.GripperGoal`
(``move`` / ``grasp``; without one, the width and force fields act as a move at the hand's
speed limit) moves the servo's reference at most at 0.1 m/s and limits the squeeze to the
goal's force (at most 70 N; <= 0 selects ``default_gripper_force_n``).

Methods whose names start with ``true_`` or that say *object* (``true_object_pose``,
``true_T_pad_object``, ``object_in_contact_with_fingers``, ``apply_object_wrench``,
``turn_object_in_hand``) are simulation-only ground truth and perturbations, for the success
judge and tests; controllers must not use them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.backend import Command, RobotState
from costream_runtime.gripper import GripperGoal
from costream_runtime.sim.franka_hand import SimFrankaHand
from costream_runtime.sim.world_builder import SceneError, apply_detents, build_world, fit_pose

GRIPPER_MAX_FORCE_N: float = 70.0
GRIPPER_MAX_WIDTH_M: float = 0.08


#: m/s or rad/s: no degree of freedom of this cell moves this fast in physics (the arm's
#: joints reach 2.6 rad/s, a dropped part a few m/s); faster is a diverged integration
DIVERGED_SPEED: float = 100.0


def _as_index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice when the indices are consecutive (views, no gather: the 1 kHz path), else them."""
    idx = np.asarray(idx, dtype=int)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


#: sensor noise is drawn in blocks of this many ticks (same stream for the same seed)
_NOISE_BLOCK = 1024


def _two_finger_sum(values: np.ndarray, f: slice | np.ndarray) -> float:
    """Sum of the two finger entries of ``values`` (two scalar reads for a slice: no array)."""
    if isinstance(f, slice):
        return float(values[f.start]) + float(values[f.start + 1])
    return float(values[f].sum())


class MujocoBackend:
    """A simulated Franka Panda + Hand in the world of a Scene Summary.

    Args:
        scene: the plan's ``scene`` dict (objects, ``robot.q``, ``robot.gripper_width``,
            ``robot.held_object``: null, an object id, or ``{"object": id, "grasp": id}``).
        seed: seed of the sensor-noise generator.
        torque_noise_std_Nm: standard deviation of the noise on ``tau_J`` and ``tau_ext``.
        base_dir: folder that relative mesh paths in the scene are resolved against.
        default_gripper_force_n: force limit used when a command gives no force.
        camera_focus_W: the point the ``closeup`` camera looks at (visual only; default:
            the fixed objects' centre).
    """

    def __init__(
        self,
        scene: Mapping[str, Any],
        seed: int = 0,
        torque_noise_std_Nm: float = 0.05,
        base_dir: str | Path = ".",
        default_gripper_force_n: float = 20.0,
        camera_focus_W: Any | None = None,
    ) -> None:
        self.scene = scene
        self.model, self.info = build_world(scene, base_dir, camera_focus_W=camera_focus_W)
        if self.info.robot is None:
            raise SceneError("the world has no robot")
        self.data = mujoco.MjData(self.model)
        self.dt_s = float(self.model.opt.timestep)
        #: some degree of freedom moved faster than DIVERGED_SPEED (see :meth:`unstable`)
        self._diverged = False
        self._rng = np.random.default_rng(seed)
        self._noise_std = float(torque_noise_std_Nm)
        self._noise = np.zeros((0, 14))
        self._noise_i = 0
        self._default_force_n = float(default_gripper_force_n)
        r = self.info.robot
        self._arm_q, self._arm_v = _as_index(r.arm_qposadr), _as_index(r.arm_dofadr)
        self._fin_q, self._fin_v = _as_index(r.finger_qposadr), _as_index(r.finger_dofadr)
        self._arm_act = _as_index(r.arm_actuator_ids)
        self._grip_act = r.gripper_actuator_id
        self._ctrl_lo = self.model.actuator_ctrlrange[self._arm_act, 0].copy()
        self._ctrl_hi = self.model.actuator_ctrlrange[self._arm_act, 1].copy()
        self._Mqacc = np.zeros(self.model.nv)
        self._wrenches: dict[int, tuple[np.ndarray, float]] = {}
        self._xfrc_dirty = False
        self._gripper_force = float("nan")
        self._renderer: mujoco.Renderer | None = None
        #: joint-torque sensor bias (7,) and its drift rate (7,) per second, Nm: None = none
        #: (an evaluation trial's model mismatch, on both tau_J and tau_ext as on a Franka)
        self.tau_bias_Nm: np.ndarray | None = None
        self.tau_drift_Nm_per_s: np.ndarray | None = None
        #: latching slots (``<object>.<affordance>``): has the detent caught the seat?
        self.latched: dict[str, bool] = dict.fromkeys(self.info.latches, False)
        self._latch_watch = list(self.info.latches.items())

        robot = scene.get("robot", {}) or {}
        q0 = np.asarray(robot.get("q", [0, -0.785, 0, -2.356, 0, 1.571, 0.785]), dtype=float)
        if q0.shape != (7,):
            raise SceneError(f"scene.robot.q: expected 7 joint angles, got {q0.shape}")
        width = float(np.clip(robot.get("gripper_width", GRIPPER_MAX_WIDTH_M), 0, 0.08))
        d = self.data
        d.qpos[self._arm_q] = q0
        d.qpos[self._fin_q] = width / 2
        kp = float(self.model.actuator_gainprm[self._grip_act, 0])
        held = robot.get("held_object")
        goal = None
        if held is not None:
            self._place_held(held)
            goal = GripperGoal("grasp", width, 0.1, GRIPPER_MAX_FORCE_N, width, 0.08)
        self.hand = SimFrankaHand(width, kp, self._default_force_n, goal)
        d.ctrl[self._grip_act] = self.hand.ref_m
        self._set_gripper_force(self.hand.force_n)
        mujoco.mj_forward(self.model, d)
        # views into MjData / MjModel, fetched once (each attribute access builds a new array)
        self._qpos, self._qvel, self._qacc, self._ctrl = d.qpos, d.qvel, d.qacc, d.ctrl
        self._qfrc_bias, self._qfrc_passive = d.qfrc_bias, d.qfrc_passive
        self._qfrc_actuator, self._actuator_force = d.qfrc_actuator, d.actuator_force
        self._tau_J, self._tau_ext = self._sense()

    # ---- Backend protocol --------------------------------------------------------------
    def read(self) -> RobotState:
        """State at the current time (torques sensed over the last step)."""
        width = self._width()
        return RobotState(
            float(self.data.time),
            self._qpos[self._arm_q].copy(),
            self._qvel[self._arm_v].copy(),
            self._tau_J.copy(),
            self._tau_ext.copy(),
            width,
            max(0.0, -float(self._actuator_force[self._grip_act])),
            self.hand.is_grasped(width, self._width_rate()),
        )

    def apply(self, cmd: Command) -> None:
        """Clamp ``cmd`` to the actuator ranges, apply it and step once (``dt_s``)."""
        tau = cmd.tau_Nm
        if not isinstance(tau, np.ndarray) or tau.dtype != np.float64:
            tau = np.asarray(tau, dtype=float)
        if tau.shape != (7,) or not math.isfinite(float(tau.sum())):
            raise ValueError(f"Command.tau_Nm must be 7 finite torques, got {cmd.tau_Nm!r}")
        if not (math.isfinite(cmd.gripper_width_m) and math.isfinite(cmd.gripper_force_n)):
            raise ValueError("Command gripper width and force must be finite")
        d = self.data
        ctrl = self._ctrl
        ctrl[self._arm_act] = np.minimum(np.maximum(tau, self._ctrl_lo), self._ctrl_hi)
        hand = self.hand
        if len(cmd) > 3 and cmd.gripper is not None:
            hand.set_goal(cmd.gripper)
        else:
            hand.set_servo(float(cmd.gripper_width_m), float(cmd.gripper_force_n))
        ctrl[self._grip_act] = hand.step(self._width(), self.dt_s)
        if hand.force_n != self._gripper_force:
            self._set_gripper_force(hand.force_n)
        if self._wrenches or self._xfrc_dirty:
            d.xfrc_applied[:] = 0.0
            self._xfrc_dirty = False
            for body, (wrench, t_end) in list(self._wrenches.items()):
                if d.time < t_end - 1e-12:
                    d.xfrc_applied[body] = wrench
                    self._xfrc_dirty = True
                else:
                    del self._wrenches[body]
        mujoco.mj_step(self.model, d)
        if not self._diverged:  # (no temporary array on the 1 kHz path)
            qv = d.qvel
            self._diverged = max(float(qv.max()), -float(qv.min())) > DIVERGED_SPEED
        if self._latch_watch:
            self._detents()
        self._tau_J, self._tau_ext = self._sense()

    def _detents(self) -> None:
        if apply_detents(self.model, self.data, self._latch_watch, self.latched):
            self._latch_watch = [(r, lt) for r, lt in self._latch_watch if not self.latched[r]]

    # ---- internals ---------------------------------------------------------------------
    def _width(self) -> float:
        """Opening between the pads: the two fingers' travel."""
        return _two_finger_sum(self._qpos, self._fin_q)

    def _width_rate(self) -> float:
        """Opening speed, m/s."""
        return _two_finger_sum(self._qvel, self._fin_v)

    def _set_gripper_force(self, force_n: float) -> None:
        self._gripper_force = force_n
        self.model.actuator_forcerange[self._grip_act] = (-force_n, force_n)

    def _joint_friction(self) -> np.ndarray:
        """The arm joints' friction torques of the last step (``frictionloss`` rows)."""
        d = self.data
        out = np.zeros(self.model.nv)
        nf = d.nf  # the friction rows follow the equality rows (MuJoCo's row order); none
        if nf:  # without any joint friction
            ne = d.ne
            rows = slice(ne, ne + nf)
            dof = d.efc_type[rows] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF
            out[d.efc_id[rows][dof]] = d.efc_force[rows][dof]  # one row per DOF
        return out[self._arm_v]

    def _sense(self) -> tuple[np.ndarray, np.ndarray]:
        mujoco.mj_mulM(self.model, self.data, self._Mqacc, self._qacc)
        v = self._arm_v
        tau_act = self._qfrc_actuator[v] + self._joint_friction()
        tau_ext = self._Mqacc[v] + self._qfrc_bias[v] - self._qfrc_passive[v] - tau_act
        if self._noise_std > 0:
            if self._noise_i >= len(self._noise):
                self._noise = self._rng.normal(0.0, self._noise_std, size=(_NOISE_BLOCK, 14))
                self._noise_i = 0
            noise = self._noise[self._noise_i]
            self._noise_i += 1
            tau_act += noise[:7]
            tau_ext += noise[7:]
        if self.tau_bias_Nm is not None:
            bias = self.tau_bias_Nm
            if self.tau_drift_Nm_per_s is not None:
                bias = bias + self.tau_drift_Nm_per_s * float(self.data.time)
            tau_act += bias
            tau_ext += bias
        return tau_act, tau_ext

    def _object(self, object_id: str) -> int:
        try:
            return self.info.object_body_id[object_id]
        except KeyError:
            if object_id in self.info.cloths:
                raise KeyError(f"object {object_id!r} is a cloth: it has no rigid body") from None
            known = sorted([*self.info.object_body_id, *self.info.cloths])
            raise KeyError(f"no object {object_id!r}; objects: {known}") from None

    def _place_held(self, held: Any) -> None:
        oid = held if isinstance(held, str) else held.get("object", held.get("id"))
        grasp_id = None if isinstance(held, str) else held.get("grasp")
        obj = next((o for o in self.scene.get("objects", []) if o.get("id") == oid), None)
        if oid in self.info.cloths:
            raise SceneError(
                f"scene.robot.held_object: {oid!r} is a cloth; a run cannot start holding one"
            )
        if obj is None or self.info.object_qposadr.get(oid) is None:
            raise SceneError(f"scene.robot.held_object: {oid!r} is not a free object")
        grasps = obj.get("grasps", [])
        grasp = next((g for g in grasps if grasp_id in (None, g.get("id"))), None)
        if grasp is None:
            raise SceneError(f"scene.robot.held_object: object {oid!r} has no grasp {grasp_id!r}")
        T_obj_tcp = SE3.from_dict(grasp["pose"])
        mujoco.mj_kinematics(self.model, self.data)
        T_W_obj = self._site_pose(self.info.robot.tcp_site_id) @ T_obj_tcp.inverse()
        a = self.info.object_qposadr[oid]
        self.data.qpos[a : a + 3] = T_W_obj.translation
        self.data.qpos[a + 3 : a + 7] = T_W_obj.quat_wxyz

    def _site_pose(self, site_id: int) -> SE3:
        d = self.data
        return SE3(d.site_xmat[site_id].reshape(3, 3), d.site_xpos[site_id])

    # ---- simulation-only ground truth (never for controllers) ---------------------------
    def true_object_pose(self, object_id: str) -> SE3:
        """Ground-truth pose ``T_W_obj`` of an object's body (sim only); of a cloth, the
        flat sheet's best fit to its vertices (:func:`~.world_builder.fit_pose`)."""
        cloth = self.info.cloths.get(object_id)
        if cloth is not None:
            return fit_pose(cloth.rest_O, self.cloth_vertices_W(object_id))
        b = self._object(object_id)
        return SE3.from_pos_quat(self.data.xpos[b], self.data.xquat[b])

    def cloth_vertices_W(self, object_id: str) -> np.ndarray:
        """Ground-truth positions (n, 3) of a cloth's vertices, world frame (sim only)."""
        c = self.info.cloths[object_id]
        return self.data.flexvert_xpos[c.vert_adr : c.vert_adr + c.vert_num].copy()

    def true_T_W_tcp(self) -> SE3:
        """Ground-truth TCP pose from MuJoCo's ``tcp`` site (sim only)."""
        return self._site_pose(self.info.robot.tcp_site_id)

    def true_T_pad_object(self, object_id: str) -> SE3:
        """Ground-truth object pose in the ``gelsight_pad`` site frame (sim only)."""
        T_W_pad = self._site_pose(self.info.robot.gelsight_site_id)
        return T_W_pad.inverse() @ self.true_object_pose(object_id)

    def tactile_shape(self, object_id: str, texture: Any = None) -> Any:
        """The object's geoms (type, size, pose in its body frame, mesh hull) as the
        simulated GelSight's shape, with ``texture`` on its box/cylinder/capsule parts.

        Raises:
            ValueError: for a cloth (the simulated sensor draws rigid solids only).
        """
        from costream_runtime.tactile.solids import shape_from_mujoco

        if object_id in self.info.cloths:
            raise ValueError("a cloth has no rigid shape for the simulated GelSight to draw")
        return shape_from_mujoco(self.model, self.info.object_geom_ids[object_id], texture)

    def true_grip_force_n(self) -> float:
        """Force the jaws squeeze with now: the gripper actuator's force (sim only)."""
        return abs(float(self._actuator_force[self._grip_act]))

    def fingers_in_contact(self, object_id: str) -> tuple[bool, bool]:
        """Whether the (left, right) finger touches the object (contact geometry; sim only)."""
        m, d = self.model, self.data
        left, right = self.info.robot.finger_body_ids
        touch = [False, False]
        cloth = self.info.cloths.get(object_id)
        obj_geoms = set() if cloth else set(self.info.object_geom_ids[self._object_name(object_id)])
        for c in d.contact[: d.ncon]:
            for i in (0, 1):
                # a flex's side of a contact has geom -1 and names the flex instead
                ours = c.flex[i] == cloth.flex_id if cloth else c.geom[i] in obj_geoms
                if ours and c.geom[1 - i] >= 0:
                    body = m.geom_bodyid[c.geom[1 - i]]
                    touch[0] |= body == left
                    touch[1] |= body == right
        return bool(touch[0]), bool(touch[1])

    def object_touches_besides_fingers(self, object_id: str) -> list[str]:
        """Names of the bodies a rigid object touches other than the two fingers (sim only)."""
        m, d = self.model, self.data
        fingers = set(self.info.robot.finger_body_ids)
        obj_geoms = set(self.info.object_geom_ids[self._object_name(object_id)])
        out: set[str] = set()
        for c in d.contact[: d.ncon]:
            for i in (0, 1):
                if c.geom[i] in obj_geoms and c.geom[1 - i] >= 0:
                    body = int(m.geom_bodyid[c.geom[1 - i]])
                    if body not in fingers:
                        out.add(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or str(body))
        return sorted(out)

    def _object_name(self, object_id: str) -> str:
        self._object(object_id)
        return object_id

    def object_in_contact_with_fingers(self, object_id: str) -> bool:
        """True when both fingers touch the object (sim only)."""
        return all(self.fingers_in_contact(object_id))

    def apply_object_wrench(self, object_id: str, wrench_W: np.ndarray, duration_s: float) -> None:
        """Push an object with ``[fx, fy, fz, tx, ty, tz]`` (N, Nm; world axes, at its centre
        of mass) for ``duration_s`` from now, via ``xfrc_applied`` (a sim-only perturbation)."""
        w = np.asarray(wrench_W, dtype=float).reshape(6)
        self._wrenches[self._object(object_id)] = (w, float(self.data.time) + float(duration_s))

    def turn_object_in_hand(
        self, object_id: str, axis_W: np.ndarray, point_W: np.ndarray, angle_rad: float
    ) -> None:
        """Turn a free object by ``angle_rad`` about the world line through ``point_W`` along
        ``axis_W`` (sim only; a perturbation): its pose is moved, its velocity left alone.
        A turn about a pad's normal through the pad keeps the held faces in their planes, so
        the squeeze and the penetration stay what the physics made them; only the part's
        orientation in the grasp changes, as when something knocks it round between the pads."""
        self._object(object_id)  # an unknown id raises, with the known ones listed
        a = self.info.object_qposadr.get(object_id)
        if a is None:
            raise ValueError(f"object {object_id!r} is fixed to the world; it cannot be turned")
        u = np.asarray(axis_W, dtype=float).reshape(3)
        u = u / np.linalg.norm(u)
        c = np.asarray(point_W, dtype=float).reshape(3)
        h = 0.5 * float(angle_rad)
        q_turn = np.array([math.cos(h), *(math.sin(h) * u)])
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, q_turn)
        R = R.reshape(3, 3)
        qpos = self.data.qpos
        qpos[a : a + 3] = c + R @ (qpos[a : a + 3] - c)
        q = np.empty(4)
        mujoco.mju_mulQuat(q, q_turn, qpos[a + 3 : a + 7].copy())
        qpos[a + 3 : a + 7] = q / np.linalg.norm(q)
        mujoco.mj_kinematics(self.model, self.data)

    def unstable(self) -> bool:
        """MuJoCo found the simulation unstable (NaN / huge accelerations) and reset it, or
        the integration diverged short of that (a degree of freedom faster than
        :data:`DIVERGED_SPEED`: a drill bit wedged between opening pads left at 500 m/s for
        280 km): what follows is not physics, so a run with this set proves nothing either
        way."""
        return self._diverged or int(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) > 0

    # ---- visualisation -----------------------------------------------------------------
    def render(self, camera: str = "overview", width: int = 640, height: int = 480) -> np.ndarray:
        """RGB image (height, width, 3) from a named camera (set MUJOCO_GL=egl when headless)."""
        if self._renderer is None or (self._renderer.width, self._renderer.height) != (
            width,
            height,
        ):
            self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render()

    def viewer(self) -> Any | None:
        """Open a passive ``mujoco.viewer`` when a display exists (else None); call its
        ``sync()`` after steps."""
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            return None
        import mujoco.viewer

        return mujoco.viewer.launch_passive(self.model, self.data)

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
