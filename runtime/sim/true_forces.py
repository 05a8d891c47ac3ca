"""True contact forces between the robot (with the part it holds) and the rest of the world.

For the world judge only (sim ground truth; no controller or estimator ever reads it): per
tick, the sum of MuJoCo's contact forces (``mujoco.mj_contactForce``) on every contact with
exactly one side in the robot's geoms or the held part's geoms — i.e. what the environment
pushes back with, the force the part is really pressed with. Contacts between the fingers and
the held part are internal and left out.

While the robot holds a part that still rests on something (a grasp closing on a part on
the table, a part lifted out of its holder), the world carries some of the part's own
weight; that support is not a force the robot causes. The meter removes it: of the
upward component of the total, up to the held part's weight ``m g`` is taken off. Resting
untouched: 0; carried in the air: 0; pushed down into a bore with ``P``: ``P``; dragged
sideways with ``P`` while resting: ``P``; pulled up against a jam (the world pulls the part
down): the whole pull.

A contact solver's single-step impact peak is not a force a guard could ever see: the
runtime's guards act on a filtered wrench estimate, and Franka's own collision reflexes on a
filtered ``tau_ext``. :class:`TrueForceMeter` therefore reports both the raw per-tick peak and
the peak of the mean over a short window (``window_s``, stated in the evaluation profile);
the judge compares the windowed peak with each stage's guard limit. The window averages the
force *vector* (the impulse over the window, as a force sensor's bandwidth does), then
takes its magnitude: a push sustained over the window counts in full, while a stiff
contact's tick-to-tick alternation (a card's edge chattering ±24 N on the table as the
fingers close on it) cancels instead of adding up as a mean of magnitudes would.
"""

from __future__ import annotations

from collections import deque

import mujoco
import numpy as np


class TrueForceMeter:
    """Per-stage peaks of the true environment contact force on robot + held part.

    Args:
        model: the MuJoCo model.
        data: its data (sampled in place).
        robot_geom_ids: every geom of the arm and hand.
        window_s: averaging window for the windowed peak, s.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        robot_geom_ids: np.ndarray,
        window_s: float = 0.01,
    ) -> None:
        self.model, self.data = model, data
        # one flag per geom, then per flex (a flex side of a contact has geom -1)
        self._robot = np.zeros(model.ngeom + model.nflex, dtype=bool)
        self._robot[np.asarray(robot_geom_ids, dtype=int)] = True
        self._n = max(1, round(window_s / model.opt.timestep))
        self._win: deque[np.ndarray] = deque(maxlen=self._n)
        self._sum = np.zeros(3)
        self._stage = -1
        self._f6 = np.zeros(6)
        g = np.asarray(model.opt.gravity, dtype=float)
        self._up = -g / max(float(np.linalg.norm(g)), 1e-9)
        self._sides: dict[tuple[int, ...], np.ndarray] = {(): self._robot}
        #: stage index -> peak per-tick magnitude, N
        self.peak_raw_n: dict[int, float] = {}
        #: stage index -> peak of the windowed mean magnitude, N
        self.peak_n: dict[int, float] = {}

    def flex_side_id(self, flex_id: int) -> int:
        """The id that stands for a flex (a held cloth) among ``held_geom_ids``."""
        return int(self.model.ngeom) + int(flex_id)

    def force_n(self, held_geom_ids: tuple[int, ...] = (), held_weight_n: float = 0.0) -> float:
        """Magnitude of the total environment contact force on robot + held part now,
        less the world's support of the held part's own weight (``held_weight_n``)."""
        return float(np.linalg.norm(self.force_W(held_geom_ids, held_weight_n)))

    def force_W(
        self, held_geom_ids: tuple[int, ...] = (), held_weight_n: float = 0.0
    ) -> np.ndarray:
        """:meth:`force_n` as the world-frame vector (a new array)."""
        d = self.data
        if d.ncon == 0:
            return np.zeros(3)
        side = self._sides.get(held_geom_ids)
        if side is None:
            side = self._robot.copy()
            side[list(held_geom_ids)] = True
            self._sides[held_geom_ids] = side
        geom = d.contact.geom
        if self.model.nflex:
            geom = np.where(geom >= 0, geom, self.model.ngeom + d.contact.flex)
        ours = side[geom]
        hits = np.flatnonzero(ours[:, 0] != ours[:, 1])
        if not len(hits):
            return np.zeros(3)
        frames = d.contact.frame
        total = np.zeros(3)
        for i in hits:
            mujoco.mj_contactForce(self.model, d, int(i), self._f6)
            f_W = self._f6[:3] @ frames[i].reshape(3, 3)  # on geom2, from geom1 (frame^T f)
            total += f_W if ours[i, 1] else -f_W
        if held_weight_n > 0.0:
            up = self._up
            support = float(total @ up)
            if support > 0.0:
                total -= min(support, held_weight_n) * up
        return total

    def sample(
        self, stage_index: int, held_geom_ids: tuple[int, ...] = (), held_weight_n: float = 0.0
    ) -> float:
        """Record this tick's force for ``stage_index``; returns the magnitude."""
        f_W = self.force_W(held_geom_ids, held_weight_n)
        f = float(np.linalg.norm(f_W))
        # Each stage's window starts from rest (a push that ends a stage is not carried
        # into the next): the mean is over the full window, so a stage's first ticks
        # cannot read one tick's impact as a 10 ms mean.
        if stage_index != self._stage:
            self._stage = stage_index
            self._sum[:] = 0.0
            self._win.clear()
        if len(self._win) == self._n:
            self._sum -= self._win[0]
        self._win.append(f_W)
        self._sum += f_W
        mean = float(np.linalg.norm(self._sum)) / self._n
        if f > self.peak_raw_n.get(stage_index, 0.0):
            self.peak_raw_n[stage_index] = f
        if mean > self.peak_n.get(stage_index, 0.0):
            self.peak_n[stage_index] = mean
        return f
