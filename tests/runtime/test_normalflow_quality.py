"""NormalFlow's quality check: fits that do not explain the target are rejected.

Frames are rendered by the real simulated GelSight (normal noise 0.01, 60 N grip) from a
knurled, a grained and a plain box face; the same reference frames also accept correct
motions, so the check is not rejecting everything.
"""

from __future__ import annotations

import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime.tactile.gelsight_sim import BoxShape, Knurl, contact_motion, render
from costream_runtime.tactile.normalflow import NormalFlowTracker
from costream_runtime.tactile.surface import Grain

FACE = (0.03, 0.012, 0.02)  # 30 x 12 mm face on the gel, its long edges in view
T_FACE = SE3.from_translation([0.0, 0.002, 0.01])
SHAPES = {
    "knurl": BoxShape(FACE, Knurl()),
    "grain": BoxShape(FACE, Grain(1.5e-3, 1e-4, seed=3)),
    "plain": BoxShape(FACE),
}


def _frame(shape, T, seed):
    return render(shape, T, grip_force_n=60.0, noise_std=0.01, rng=np.random.default_rng(seed))


def _tracker(name):
    ref = _frame(SHAPES[name], T_FACE, 1)
    tr = NormalFlowTracker()
    tr.set_reference(ref.normal, ref.depth, ref.mask)
    return tr, ref


@pytest.mark.parametrize(
    ("ref", "other"), [("knurl", "plain"), ("grain", "knurl"), ("plain", "grain")]
)
def test_rejects_an_unrelated_contact(ref, other):
    tr, _ = _tracker(ref)
    cur = _frame(SHAPES[other], T_FACE, 2)
    r = tr.estimate(cur.normal, cur.depth, cur.mask)
    assert not r.ok
    assert not r.lost_track  # same footprint: only the quality check can tell
    assert r.rejected and "explains" in r.reason
    assert r.noise_ratio > 4.0


@pytest.mark.parametrize("name", ["knurl", "grain"])
def test_accepts_a_correct_small_motion(name):
    tr, ref = _tracker(name)
    T = SE3.from_rpy_deg([3e-4, -2e-4, 0.0], [0.0, 0.0, 2.0]) @ T_FACE
    cur = _frame(SHAPES[name], T, 2)
    r = tr.estimate(cur.normal, cur.depth, cur.mask)
    gt = contact_motion(T_FACE, T, ref.indentation_m, cur.indentation_m)
    dt_m, dr_rad = r.T_ref_cur.distance(gt)
    assert r.ok and not r.rejected and r.reason == ""
    assert dt_m < 0.02e-3 and np.degrees(dr_rad) < 0.1
    assert r.noise_ratio < 1.0 and r.shared_curvature > 0.9


def test_rejects_a_motion_beyond_its_basin_and_tracks_it_warm_started():
    tr, ref = _tracker("grain")
    T = SE3.from_translation([5e-3, 0.0, 0.0]) @ T_FACE  # 5 mm: ~3 grain periods away
    cur = _frame(SHAPES["grain"], T, 2)
    gt = contact_motion(T_FACE, T, ref.indentation_m, cur.indentation_m)
    cold = tr.estimate(cur.normal, cur.depth, cur.mask)
    assert not cold.ok and cold.rejected  # converged to the wrong place: rejected
    assert cold.T_ref_cur.distance(gt)[0] > 1e-3
    near = SE3.from_translation([0.2e-3, -0.1e-3, 0.0]) @ gt
    warm = tr.estimate(cur.normal, cur.depth, cur.mask, init=near)
    assert warm.ok
    assert warm.T_ref_cur.distance(gt)[0] < 0.02e-3


def test_rejects_when_the_fit_moves_the_relief_off_the_contact():
    tr, _ = _tracker("knurl")
    tr.min_shared_curvature = 1.01  # no fit can share more than all of the curvature
    cur = _frame(SHAPES["knurl"], T_FACE, 2)
    r = tr.estimate(cur.normal, cur.depth, cur.mask)
    assert not r.ok and r.rejected and "shared curvature" in r.reason
