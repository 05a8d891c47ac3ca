"""Physical variation and controller-model mismatch of one trial, applied to sim and model.

Drawn by :func:`draw_physics` from the evaluation profile's ``physics`` and
``model_mismatch`` blocks (one seeded generator per trial), applied by :func:`apply_physics`
to the MuJoCo world (friction per contact pair, object masses (a cloth's: its vertices'),
unmodelled joint friction, joint-torque sensor bias and drift) and by
:func:`mismatched_model` to the controller's Pinocchio model (a payload mass and
centre-of-mass error at the flange). Every number drawn is returned as plain data, so that
a trial records what it ran with.

Friction per contact pair: the pads carry MuJoCo contact ``priority`` 1, so a pad's friction
alone decides the pad-part pair; scaling each object's geoms scales its pairs with the world
(MuJoCo takes the larger friction of two same-priority geoms).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from costream_runtime.robot_model import RobotModel
from costream_runtime.sim.world_builder import CLOTH_PAD_GEOMS, PAD_GEOMS


def _u(rng: np.random.Generator, lo_hi: list[float]) -> float:
    lo, hi = (float(v) for v in lo_hi)
    return float(rng.uniform(lo, hi))


def _ball(rng: np.random.Generator, radius: float) -> list[float]:
    """A vector uniform in direction with length uniform in [0, radius]."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    return (d * rng.uniform(0.0, radius)).round(6).tolist()


def draw_physics(
    rng: np.random.Generator, profile: dict[str, Any], scene: dict[str, Any]
) -> dict[str, Any]:
    """One trial's physical parameters (plain data)."""
    ph, mm = profile["physics"], profile["model_mismatch"]
    movable = [o for o in scene["objects"] if not o.get("fixed", False)]
    jf = ph["joint_friction_nm"]
    return {
        "pad_friction_factor": round(_u(rng, ph["pad_friction_factor"]), 4),
        "object_friction_factor": {
            o["id"]: round(_u(rng, ph["object_friction_factor"]), 4) for o in scene["objects"]
        },
        "mass_factor": {o["id"]: round(_u(rng, ph["mass_factor"]), 4) for o in movable},
        "joint_friction_nm": [round(_u(rng, jf["j1_4"]), 4) for _ in range(4)]
        + [round(_u(rng, jf["j5_7"]), 4) for _ in range(3)],
        "payload_mass_error_kg": round(_u(rng, mm["payload_mass_kg"]), 4),
        "payload_com_error_m": [
            round(float(rng.uniform(-mm["payload_com_m"], mm["payload_com_m"])), 5)
            for _ in range(3)
        ],
        "tau_bias_wrench": [*_ball(rng, mm["bias_force_n"]), *_ball(rng, mm["bias_torque_nm"])],
        "tau_drift_wrench_per_s": [*_ball(rng, mm["drift_force_n_per_s"]), 0.0, 0.0, 0.0],
    }


def apply_physics(backend: Any, model: RobotModel, phys: dict[str, Any]) -> None:
    """Apply ``phys`` to the simulated world in ``backend`` (before the run starts).

    The sensor bias and drift are given as end-effector wrenches and turned into joint
    torques with the TCP Jacobian at the start configuration (``tau = J^T F``): what a
    Franka's ``tau_ext_hat`` offsets amount to at the hand.
    """
    m, info = backend.model, backend.info
    for name in (*PAD_GEOMS, *CLOTH_PAD_GEOMS):
        gid = m.geom(name).id
        m.geom_friction[gid, 0] *= phys["pad_friction_factor"]
    for oid, f in phys["object_friction_factor"].items():
        for gid in info.object_geom_ids.get(oid, ()):
            m.geom_friction[gid, 0] *= f
        if oid in info.cloths:
            m.flex_friction[info.cloths[oid].flex_id, 0] *= f
    for oid, f in phys["mass_factor"].items():
        cloth = info.cloths.get(oid)
        bodies = cloth.body_ids if cloth is not None else [info.object_body_id[oid]]
        for b in bodies:  # a cloth's mass is its vertices'
            m.body_mass[b] *= f
            m.body_inertia[b] *= f
        dof = info.object_dofadr.get(oid)
        if cloth is None and dof is not None:  # the spin-inertia floor scales alike
            m.dof_armature[dof + 3 : dof + 6] *= f
    dof = np.asarray(info.robot.arm_dofadr, dtype=int)
    m.dof_frictionloss[dof] = phys["joint_friction_nm"]
    s = backend.read()
    model.update(s.q, s.dq)
    J = model.J_tcp
    backend.tau_bias_Nm = J.T @ np.asarray(phys["tau_bias_wrench"], dtype=float)
    backend.tau_drift_Nm_per_s = J.T @ np.asarray(phys["tau_drift_wrench_per_s"], dtype=float)


def mismatched_model(phys: dict[str, Any]) -> RobotModel:
    """The controller's model with the trial's payload error at the flange (link 7)."""
    base = RobotModel.load()
    pm = base.model.copy()
    j7 = pm.njoints - 1
    flange = pm.frames[pm.getFrameId("flange")].placement.translation
    dm = float(phys["payload_mass_error_kg"])
    com = np.asarray(flange) + np.asarray(phys["payload_com_error_m"], dtype=float)
    # a point mass (no rotational inertia of its own) added to link 7's inertia
    pm.inertias[j7] = pm.inertias[j7] + pin.Inertia(dm, com, np.zeros((3, 3)))
    return RobotModel(pm)
