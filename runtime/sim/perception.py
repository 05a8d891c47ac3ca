"""Re-observation of the scene in simulation (what a perception stack would report).

``observe(object_id)`` returns the simulated object's true pose perturbed by the noise its
Scene Summary geometry source states (``pose_sigma_m`` in each axis, ``pose_sigma_deg``
about a random axis), from a seeded generator. The runtime re-grounds a stage's anchor with
these observations (recovery rule ``reground``); on hardware a perception node fills the
same role.
"""

from typing import Any

import numpy as np

from costream_plan.se3 import SE3


class SimPerception:
    def __init__(self, backend: Any, scene: dict[str, Any], seed: int = 0) -> None:
        self.backend = backend
        self.sigma = {o["id"]: o["geometry_source"] for o in scene["objects"]}
        self.rng = np.random.default_rng(seed + 104729)

    def observe(self, object_id: str) -> SE3:
        T = self.backend.true_object_pose(object_id)
        src = self.sigma.get(object_id, {})
        s_m = float(src.get("pose_sigma_m", 0.0))
        s_rad = np.deg2rad(float(src.get("pose_sigma_deg", 0.0)))
        axis = self.rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        xi = np.concatenate([self.rng.normal(0.0, s_m, 3), axis * self.rng.normal(0.0, s_rad)])
        return T @ SE3.exp(xi)
