"""Re-observation of the scene in simulation (what a perception stack would report).

``observe(object_id)`` returns the simulated object's true pose perturbed by the noise its
Scene Summary geometry source states (``pose_sigma_m`` in each axis, ``pose_sigma_deg``
about a random axis), from a seeded generator. The runtime re-grounds a stage's anchor with
these observations (recovery rule ``reground``); on hardware a perception node fills the
same role.
"""

import math
from typing import Any

import numpy as np

from costream_plan.se3 import SE3


def pose_error(rng: np.random.Generator, source: dict[str, Any], clip: float = math.inf) -> SE3:
    """A perception error with a geometry source's stated noise: ``pose_sigma_m`` per axis
    and ``pose_sigma_deg`` about a random axis, each normal draw truncated at ``clip``
    sigmas (evaluation draws truncate; re-observation does not)."""
    s_m = float(source.get("pose_sigma_m", 0.0))
    s_rad = math.radians(float(source.get("pose_sigma_deg", 0.0)))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    t = np.clip(rng.normal(0.0, 1.0, 3), -clip, clip) * s_m
    a = float(np.clip(rng.normal(0.0, 1.0), -clip, clip)) * s_rad
    return SE3.exp(np.concatenate([t, axis * a]))


class SimPerception:
    def __init__(self, backend: Any, scene: dict[str, Any], seed: int = 0) -> None:
        self.backend = backend
        self.sigma = {o["id"]: o["geometry_source"] for o in scene["objects"]}
        self.rng = np.random.default_rng(seed + 104729)

    def observe(self, object_id: str) -> SE3:
        T = self.backend.true_object_pose(object_id)
        return T @ pose_error(self.rng, self.sigma.get(object_id, {}))
