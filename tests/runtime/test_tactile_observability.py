"""Observability is explicit: what the contact cannot show is named, not guessed.

Runtime: the tracker reports a contact without relief (a smooth flat face covering the
gel) and the directions a contact cannot pin (along a straight edge, along a smooth
rod), and keeps its estimate out of them. Compile time: the same case from the declared
geometry, surface and grasp (lint CS112 is tested in tests/compiler/test_lint.py).
"""

from __future__ import annotations

import numpy as np

from costream_compiler.tactile_observability import untrackable_reason
from costream_plan.se3 import SE3
from costream_runtime.reactive import TactileResidual
from costream_runtime.tactile.gelsight_sim import BoxShape, CylinderShape, Knurl, render
from costream_runtime.tactile.normalflow import NormalFlowTracker

RNG_SEED = 5


def _tracker(shape, T):
    f = render(shape, T, grip_force_n=60.0, noise_std=0.01, rng=np.random.default_rng(RNG_SEED))
    tr = NormalFlowTracker()
    tr.set_reference(f.normal, f.depth, f.mask)
    return tr


def test_a_smooth_face_covering_the_gel_has_no_trackable_relief():
    tr = _tracker(BoxShape((0.04, 0.03, 0.02)), SE3.from_translation([0, 0, 0.01]))
    assert "no trackable relief" in tr.untrackable_reason
    knurled = _tracker(BoxShape((0.04, 0.03, 0.02), Knurl()), SE3.from_translation([0, 0, 0.01]))
    assert knurled.untrackable_reason == "" and knurled.unobservable_directions == []


def test_an_edge_pins_all_but_the_motion_along_it_and_the_estimate_stays_out_of_it():
    # A 12 mm wide face: its two long edges (along the sensor x) are in view.
    shape, T0 = BoxShape((0.03, 0.012, 0.02)), SE3.from_translation([0.0, 0.002, 0.01])
    tr = _tracker(shape, T0)
    assert tr.untrackable_reason == ""
    assert tr.unobservable_directions == ["x"]
    D = SE3.from_translation([0.5e-3, 0.2e-3, 0.0])  # 0.5 mm along the edge, 0.2 across
    cur = render(shape, D @ T0, grip_force_n=60.0, noise_std=0.01,
                 rng=np.random.default_rng(RNG_SEED + 1))  # fmt: skip
    r = tr.estimate(cur.normal, cur.depth, cur.mask)
    assert r.ok
    t = r.T_ref_cur.translation
    assert abs(t[0]) < 1e-6  # along the edge: stays at the start (1 um), no noise walk
    assert abs(t[1] - 0.2e-3) < 0.02e-3


def test_a_smooth_rod_cannot_show_slip_along_its_axis():
    rod = CylinderShape(0.004, 0.07)
    tr = _tracker(rod, SE3.from_rpy_deg([0.0, 0.0, 0.004], [90.0, 0.0, 0.0]))  # axis along y
    assert tr.untrackable_reason == "" and tr.unobservable_directions == ["y"]


class _Still:
    """A tactile source over a scripted world: a part resting on the gel."""

    def __init__(self, shape, T):
        self.shape, self.T = shape, T

    def capture(self):
        return self.T, 60.0

    def draw(self, state, t_s):
        return render(self.shape, state[0], grip_force_n=state[1], noise_std=0.01,
                      rng=np.random.default_rng(RNG_SEED), t_s=t_s)  # fmt: skip

    def frame(self, t_s):
        return self.draw(self.capture(), t_s)

    def T_tcp_sensor(self):
        return SE3.identity()


def test_the_residual_says_why_it_cannot_run():
    flat = TactileResidual(_Still(BoxShape((0.04, 0.03, 0.02)), SE3.from_translation([0, 0, 0.01])))
    assert flat.set_reference(0.0) is False
    assert flat.T_tcp_s is None and "no trackable relief" in flat.unavailable
    lifted = TactileResidual(
        _Still(BoxShape((0.01, 0.01, 0.01)), SE3.from_translation([0, 0, 0.01]))
    )
    assert lifted.set_reference(0.0) is False and "does not touch" in lifted.unavailable
    edge = TactileResidual(
        _Still(BoxShape((0.03, 0.012, 0.02)), SE3.from_translation([0, 0.002, 0.01]))
    )
    assert edge.set_reference(0.0) is True and edge.unavailable == ""


def test_compile_time_check_follows_the_window_and_the_declared_surface():
    card = {"type": "box", "size": [0.1, 0.012, 0.06]}  # the GPU of examples/gpu_insertion
    low = SE3.from_rpy_deg([0, 0, 0.02], [180, 0, 0])  # top edge 10 mm away: out of view
    high = SE3.from_rpy_deg([0, 0, 0.025], [180, 0, 0])  # 5 mm: inside the 7.6 mm half-window
    assert "covers the whole" in untrackable_reason(card, None, low)
    assert untrackable_reason(card, None, high) == ""
    knurl = {"relief": "knurl", "amplitude_mm": 0.1, "period_mm": 1.0}
    assert untrackable_reason(card, knurl, low) == ""
    rod = {"type": "cylinder", "radius": 0.004, "height": 0.07}
    assert untrackable_reason(rod, None, low) == ""


class _Held(_Still):
    """A part held off its nominal pose; the model's prediction is noise-free."""

    T_tcp_s = SE3.from_rpy_deg([0.0, 0.01, 0.0], [90.0, 0.0, 0.0])  # pad normal = tcp -y

    def predict(self, T_sensor_obj, indentation_m):
        return render(self.shape, T_sensor_obj, indentation_m=indentation_m, noise_std=0.0)

    def T_tcp_sensor(self):
        return self.T_tcp_s


def test_the_grasp_offset_moves_into_the_in_hand_estimate_where_the_contact_sees_it():
    # The part is held 1.5 mm along its edge (unobservable) and 0.4 mm across it (seen)
    # from where the plan believes; the in-hand estimate takes the seen part only, and
    # the residual then cancels no more than the motion since the grasp.
    shape, T0 = BoxShape((0.03, 0.012, 0.02)), SE3.from_translation([0.0, 0.002, 0.01])
    offset = SE3.from_translation([1.5e-3, 0.4e-3, 0.0])
    src = _Held(shape, offset @ T0)
    nominal = src.T_tcp_s @ T0  # T_tcp_obj the plan believes
    est = TactileResidual(src)
    assert est.set_reference(0.0, nominal)
    assert "in-hand offset from the nominal pose measured" in est.grasp_note
    assert est.last is not None and np.linalg.norm(est.last.residual_tcp.log()) > 0.3e-3
    C = est.take_grasp_offset()
    assert C is not None
    d = src.T_tcp_s.inverse() @ (C @ nominal) @ T0.inverse()  # estimate - nominal (sensor)
    assert abs(d.translation[1] - 0.4e-3) < 0.03e-3  # across the edge: measured
    assert abs(d.translation[0]) < 0.01e-3  # along it (1.5 mm off): the nominal, no guess
    assert np.linalg.norm(est.last.residual_tcp.log()) < 1e-12
    later = est.process(src.capture(), 0.04)  # the part has not moved since the grasp
    assert later.ok and np.linalg.norm(later.residual_tcp.translation) < 0.05e-3
    assert est.take_grasp_offset() is not None  # idempotent: the same offset again


def test_no_grasp_offset_is_handed_over_without_a_nominal_pose():
    shape, T0 = BoxShape((0.03, 0.012, 0.02)), SE3.from_translation([0.0, 0.002, 0.01])
    est = TactileResidual(_Held(shape, T0))
    assert est.set_reference(0.0)
    assert est.take_grasp_offset() is None
