"""The controller's rigid-body model of the Panda arm, on Pinocchio (same code on hardware).

The model is read from the packaged MJCF (``assets/franka_panda.xml``) with
``pinocchio.buildModelFromMJCF`` and reduced to the seven arm joints with
``pinocchio.buildReducedModel`` (the finger joints are locked at 0; their masses stay in the
composite link 7 body). Each control tick calls :meth:`RobotModel.update` once, which runs

* ``pinocchio.computeAllTerms(model, data, q, dq)``: forward kinematics, the joint Jacobians
  ``data.J``, the joint-space inertia ``data.M`` (CRBA, including the rotor ``armature``), the
  nonlinear effects ``data.nle = C(q, dq) dq + g(q)`` and the generalized gravity ``data.g``;
* ``pinocchio.updateFramePlacement(model, data, tcp_id)``: ``data.oMf[tcp_id]``;
* ``pinocchio.getFrameJacobian(model, data, tcp_id, LOCAL_WORLD_ALIGNED)``.

The equations of motion these terms belong to are

    M(q) ddq + C(q, dq) dq + g(q) = tau + tau_ext,     tau_ext = J_tcp(q)^T F_ext,

where ``J_tcp`` maps ``dq`` to the TCP twist ``[v; w]``: the linear velocity of the TCP
point and the angular velocity, both expressed in world (base) axes
(``LOCAL_WORLD_ALIGNED``). The world frame is the robot base frame ``panda_link0``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from costream_plan.se3 import SE3

ARM_JOINT_NAMES: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")


def panda_asset_path() -> Path:
    """Path of the packaged Franka Panda MJCF (``costream_runtime/assets/franka_panda.xml``)."""
    return Path(str(resources.files("costream_runtime") / "assets" / "franka_panda.xml"))


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class RobotModel:
    """Kinematics and dynamics of the 7-DoF arm for one control tick.

    Usage::

        model = RobotModel.load()
        model.update(q, dq)                 # once per tick
        tau = model.J_tcp.T @ F + model.nle  # read-only properties

    Args:
        model: a Pinocchio model with exactly the seven arm joints.
        tcp_frame: name of the TCP frame in ``model``.
        flange_frame: name of the flange frame in ``model``.
    """

    def __init__(self, model: pin.Model, tcp_frame: str = "tcp", flange_frame: str = "flange"):
        if model.nq != 7 or model.nv != 7:
            raise ValueError(f"RobotModel expects a 7-DoF arm model, got nq={model.nq}")
        names = [f.name for f in model.frames]
        for frame in (tcp_frame, flange_frame):
            if not model.existFrame(frame):
                raise ValueError(f"frame {frame!r} not in the model. Available frames: {names}")
        self.model = model
        self.data = model.createData()
        self._tcp_id = model.getFrameId(tcp_frame)
        self._flange_id = model.getFrameId(flange_frame)
        self.q_min = _readonly(np.array(model.lowerPositionLimit))
        self.q_max = _readonly(np.array(model.upperPositionLimit))
        self._q = np.zeros(7)
        self._dq = np.zeros(7)
        self._updated = False
        self._T_W_tcp: SE3 | None = None
        self._R, self._p = np.eye(3), np.zeros(3)
        self._J = np.zeros((6, 7))
        self._M = np.zeros((7, 7))
        self._M_valid = False
        self._nle = np.zeros(7)
        self._g = np.zeros(7)

    @classmethod
    def load(cls, mjcf_path: str | Path | None = None) -> RobotModel:
        """Build from the MJCF (default: the packaged Panda), arm joints only.

        Calls ``pin.buildModelFromMJCF(path)`` then ``pin.buildReducedModel(full, locked, q0)``
        with the finger joints locked at their neutral (closed, 0 m) position.
        """
        path = str(panda_asset_path() if mjcf_path is None else mjcf_path)
        full = pin.buildModelFromMJCF(path)
        locked = [full.getJointId(n) for n in FINGER_JOINT_NAMES if full.existJointName(n)]
        reduced = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
        return cls(reduced)

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Recompute the per-tick terms at joint positions ``q`` (rad), velocities ``dq`` (rad/s).

        Per tick (what the controllers use): ``pin.computeJointJacobians`` (forward kinematics
        + joint Jacobians), ``pin.updateFramePlacement`` and ``pin.getFrameJacobian`` for the
        TCP, ``pin.nonLinearEffects`` (RNEA with zero acceleration: C(q, dq) dq + g(q)) and
        ``pin.computeGeneralizedGravity``. The inertia ``M`` is computed on first access
        (``pin.crba``), since the control tick does not need it.
        """
        if not (isinstance(q, np.ndarray) and q.dtype == np.float64 and q.shape == (7,)):
            q = np.asarray(q, dtype=float).reshape(7)
        if not (isinstance(dq, np.ndarray) and dq.dtype == np.float64 and dq.shape == (7,)):
            dq = np.asarray(dq, dtype=float).reshape(7)
        self._q, self._dq = q, dq
        model, data, tcp = self.model, self.data, self._tcp_id
        pin.computeJointJacobians(model, data, q)
        oMf = pin.updateFramePlacement(model, data, tcp)
        # Pinocchio returns fresh arrays here (no views into `data`: tested), so the terms of
        # one update stay valid after the next
        self._R = oMf.rotation
        self._p = oMf.translation
        self._J = pin.getFrameJacobian(model, data, tcp, pin.LOCAL_WORLD_ALIGNED)
        self._nle, self._g = self._dynamics(q, dq)
        self._T_W_tcp = None
        self._M_valid = False
        self._updated = True

    def _dynamics(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(nle, g)`` at ``q, dq``: RNEA with zero acceleration and the gravity torques
        (a backend with its own model of the arm overrides this, e.g. on hardware)."""
        model, data = self.model, self.data
        nle = pin.nonLinearEffects(model, data, q, dq)
        return nle, pin.computeGeneralizedGravity(model, data, q)

    def raw_terms(self) -> tuple[np.ndarray, ...]:
        """``(R_W_tcp, p_W_tcp, J_tcp, nle, g)`` of the last update as plain arrays (the
        control tick's inputs; do not modify)."""
        return self._R, self._p, self._J, self._nle, self._g

    def _check(self) -> None:
        if not self._updated:
            raise RuntimeError("RobotModel.update(q, dq) must be called before reading terms")

    @property
    def q(self) -> np.ndarray:
        """Joint positions of the last update (rad)."""
        return self._q.copy()

    @property
    def T_W_tcp(self) -> SE3:
        """TCP pose in the world (= robot base) frame."""
        self._check()
        if self._T_W_tcp is None:
            self._T_W_tcp = SE3(self._R, self._p)
        return self._T_W_tcp

    @property
    def J_tcp(self) -> np.ndarray:
        """6x7 TCP Jacobian ``[linear; angular]``, LOCAL_WORLD_ALIGNED (read-only)."""
        self._check()
        return _readonly(self._J)

    @property
    def M(self) -> np.ndarray:
        """7x7 joint-space inertia including rotor armature, kg m² (read-only)."""
        self._check()
        if not self._M_valid:
            M = pin.crba(self.model, self.data, self._q)
            M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
            self._M = _readonly(M)
            self._M_valid = True
        return self._M

    @property
    def nle(self) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques ``C(q, dq) dq + g(q)``, Nm (read-only)."""
        self._check()
        return _readonly(self._nle)

    @property
    def gravity(self) -> np.ndarray:
        """Gravity torques ``g(q)``, Nm (read-only)."""
        self._check()
        return _readonly(self._g)

    def T_W_flange(self) -> SE3:
        """Flange pose at the last update's ``q`` (one extra frame placement)."""
        self._check()
        oMf = pin.updateFramePlacement(self.model, self.data, self._flange_id)
        return SE3(oMf.rotation, oMf.translation)

    def frame_pose(self, frame: str) -> SE3:
        """Pose of any named model frame at the last update's ``q``."""
        self._check()
        if not self.model.existFrame(frame):
            names = [f.name for f in self.model.frames]
            raise ValueError(f"frame {frame!r} not in the model. Available frames: {names}")
        oMf = pin.updateFramePlacement(self.model, self.data, self.model.getFrameId(frame))
        return SE3(oMf.rotation, oMf.translation)
