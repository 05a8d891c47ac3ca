"""Simulated GelSight Mini and the NormalFlow in-hand pose tracker (real renderer, real solver)."""

from __future__ import annotations

import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime.tactile import normalflow as nf
from costream_runtime.tactile.gelsight_sim import (
    GELSIGHT_MINI,
    BoxShape,
    CylinderShape,
    HelicalFlutes,
    Knurl,
    contact_motion,
    object_motion_from_contact,
    render,
    standard_normal_f32,
)
from costream_runtime.tactile.normalflow import NormalFlowTracker

R_BIT_M = 0.004
IND_M = 0.8e-3
BIT = CylinderShape(R_BIT_M, 0.06, HelicalFlutes(runout_z_m=0.0))
# Bit axis along sensor x, resting on the gel (what the physics engine reports).
T_S_BIT = SE3.from_translation([0.0, 0.0, R_BIT_M]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])


@pytest.fixture(scope="module")
def ref_frame():
    return render(BIT, T_S_BIT, indentation_m=IND_M)


@pytest.fixture(scope="module")
def tracker(ref_frame):
    tr = NormalFlowTracker()
    tr.set_reference(ref_frame.normal, ref_frame.depth, ref_frame.mask)
    return tr


def _errors(est: SE3, gt: SE3) -> tuple[float, float]:
    dt_m, dr_rad = est.distance(gt)
    return dt_m * 1e3, float(np.degrees(dr_rad))


# ---- sensor model ---------------------------------------------------------------------------
def test_frame_shapes_and_unit_normals(ref_frame):
    H, W = GELSIGHT_MINI.shape
    assert (H, W) == (240, 320)
    assert ref_frame.normal.shape == (H, W, 3)
    assert ref_frame.depth.shape == ref_frame.mask.shape == (H, W)
    assert ref_frame.mask.dtype == bool
    np.testing.assert_allclose(np.linalg.norm(ref_frame.normal, axis=-1), 1.0, atol=1e-12)
    # The deepest point is the full indentation (blur keeps the plateau of a 4 mm bit).
    assert ref_frame.depth.max() == pytest.approx(IND_M, rel=0.02)
    assert ref_frame.depth.min() >= 0.0


def test_no_contact_gives_empty_mask_and_flat_gel():
    lifted = SE3.from_translation([0.0, 0.0, 2e-3]) @ T_S_BIT
    f = render(BIT, lifted, indentation_m=IND_M)
    assert not f.mask.any()
    np.testing.assert_allclose(f.normal[..., 2], 1.0)
    assert np.abs(f.depth).max() == 0.0


def test_deeper_indentation_gives_larger_patch():
    areas = [render(BIT, T_S_BIT, indentation_m=d).mask.sum() for d in (0.3e-3, 0.6e-3, 1e-3)]
    assert areas[0] > 0
    assert areas[0] < areas[1] < areas[2]
    # Patch half-width of a cylinder pressed d deep: sqrt(2 r d); check at 1 mm.
    width_px = render(BIT, T_S_BIT, indentation_m=1e-3).mask[:, 10].sum()
    expected_px = 2 * np.sqrt(2 * R_BIT_M * 1e-3) / (GELSIGHT_MINI.mm_per_pixel * 1e-3)
    assert width_px == pytest.approx(expected_px, rel=0.1)


def test_normals_follow_the_gel_slope(ref_frame):
    # Bit along x at y = 0: the gel rises toward +y, so the gel normal leans to -y there.
    col = 10
    rows = np.nonzero(ref_frame.mask[:, col])[0]
    upper, lower = rows[len(rows) // 4], rows[3 * len(rows) // 4]
    assert ref_frame.normal[lower, col, 1] < -0.1
    assert ref_frame.normal[upper, col, 1] > 0.1


def test_flutes_and_knurl_relief():
    flutes = HelicalFlutes(lead_m=0.04, depth_m=2e-4)
    assert flutes.helix_angle_deg(0.004) == pytest.approx(np.degrees(np.arctan(0.2 * np.pi)))
    u = np.linspace(-0.0126, 0.0126, 50)
    rel = flutes.relief_m(u, np.zeros_like(u), 2 * np.pi * 0.004)
    assert rel.max() == pytest.approx(2e-4, rel=1e-3) and rel.min() == 0.0
    knurl = Knurl(pitch_m=1e-3, depth_m=1e-4)
    circ = 2 * np.pi * 0.005
    v = np.linspace(0, 0.01, 7)
    # The knurl closes around the circumference (no seam).
    np.testing.assert_allclose(
        knurl.relief_m(np.full(7, -circ / 2), v, circ),
        knurl.relief_m(np.full(7, circ / 2), v, circ),
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="CylinderShape only"):
        BoxShape((0.01, 0.01, 0.01), HelicalFlutes())


def test_box_edges_in_the_patch():
    box = BoxShape((0.008, 0.03, 0.01))
    f = render(box, SE3.from_translation([0.0, 0.0, 0.005]), indentation_m=0.5e-3)
    cols = np.nonzero(f.mask.any(axis=0))[0]
    width_mm = (cols[-1] - cols[0] + 1) * GELSIGHT_MINI.mm_per_pixel
    assert width_mm == pytest.approx(8.0, abs=0.6)  # the gel blur spreads the rim
    assert f.mask.all(axis=0)[cols[5] : cols[-5]].all()  # spans all rows (30 mm > pad)


def test_render_rejects_bad_parameters():
    with pytest.raises(ValueError, match="indentation_m"):
        render(BIT, T_S_BIT, indentation_m=float("nan"))
    with pytest.raises(ValueError, match="grip_force_n"):
        render(BIT, T_S_BIT, grip_force_n=-1.0)
    with pytest.raises(ValueError, match="SE3"):
        render(BIT, np.eye(4), indentation_m=IND_M)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="radius_m"):
        CylinderShape(0.0, 0.05)


def test_indentation_is_a_signed_offset():
    """A part the physics already holds 1 mm into the pad's plane (a soft contact) and
    pushed in by ``IND_M - 1 mm`` (negative) is the same contact as the part on the plane
    pushed in by ``IND_M``."""
    sunk = SE3.from_translation([0.0, 0.0, -1e-3]) @ T_S_BIT
    a = render(BIT, T_S_BIT, indentation_m=IND_M)
    b = render(BIT, sunk, indentation_m=IND_M - 1e-3)
    assert IND_M - 1e-3 < 0.0 and a.mask.any()
    np.testing.assert_allclose(b.depth, a.depth, atol=1e-12)
    np.testing.assert_array_equal(b.mask, a.mask)


def test_contact_motion_round_trip():
    D = SE3.from_rpy_deg([1e-3, -2e-4, 0.0], [1.0, -1.5, 7.0])
    gt = contact_motion(T_S_BIT, D @ T_S_BIT, IND_M)
    assert object_motion_from_contact(gt, IND_M).allclose(D, atol=1e-12)
    # A pure in-plane motion is the same for the contact geometry and the object.
    P = SE3.from_rpy_deg([1e-3, 0.0, 0.0], [0.0, 0.0, 5.0])
    assert contact_motion(T_S_BIT, P @ T_S_BIT, IND_M).allclose(P, atol=1e-12)


# ---- estimator ------------------------------------------------------------------------------
CASES = {
    "identity": ([0, 0, 0], [0, 0, 0]),
    "x+1mm (axial)": ([1e-3, 0, 0], [0, 0, 0]),
    "x+2mm (axial)": ([2e-3, 0, 0], [0, 0, 0]),
    "y-2mm (lateral)": ([0, -2e-3, 0], [0, 0, 0]),
    "yaw 10deg": ([0, 0, 0], [0, 0, 10]),
    "yaw -6deg": ([0, 0, 0], [0, 0, -6]),
    "roll 1.5deg": ([0, 0, 0], [1.5, 0, 0]),
    "pitch 1.5deg": ([0, 0, 0], [0, 1.5, 0]),
    "press 0.2mm": ([0, 0, -2e-4], [0, 0, 0]),
    "combo": ([1e-3, -1e-3, 0], [1, -1, 8]),
    "combo 2": ([-1.5e-3, 0.8e-3, 1e-4], [-0.8, 1.2, -5]),
}


@pytest.mark.parametrize("pos, rpy", CASES.values(), ids=CASES.keys())
def test_recovers_synthetic_motion_without_noise(tracker, pos, rpy):
    T_cur = SE3.from_rpy_deg(pos, rpy) @ T_S_BIT
    f = render(BIT, T_cur, indentation_m=IND_M)
    res = tracker.estimate(f.normal, f.depth, f.mask)
    assert res.ok and not res.lost_track
    e_mm, e_deg = _errors(res.T_ref_cur, contact_motion(T_S_BIT, T_cur, IND_M))
    assert e_mm < 0.05 and e_deg < 0.2, (e_mm, e_deg)
    assert res.shared_pixels > 0.8 * tracker.n_reference_samples


def test_frame_convention(tracker):
    # +1 mm along sensor x gives translation +1 mm x and no rotation.
    f = render(BIT, SE3.from_translation([1e-3, 0, 0]) @ T_S_BIT, indentation_m=IND_M)
    T = tracker.estimate(f.normal, f.depth, f.mask).T_ref_cur
    np.testing.assert_allclose(T.translation, [1e-3, 0, 0], atol=2e-5)
    np.testing.assert_allclose(T.rotation, np.eye(3), atol=1e-3)
    # A turn about the pad normal through the pad centre is Rz(θ), no translation.
    Rz = SE3.from_rpy_deg([0, 0, 0], [0, 0, 6.0])
    f = render(BIT, Rz @ T_S_BIT, indentation_m=IND_M)
    T = tracker.estimate(f.normal, f.depth, f.mask).T_ref_cur
    np.testing.assert_allclose(T.rotation, Rz.rotation, atol=2e-3)
    np.testing.assert_allclose(T.translation, 0.0, atol=2e-5)
    # Pressing deeper moves the contact geometry toward -z (into the gel).
    f = render(BIT, T_S_BIT, indentation_m=IND_M + 1e-4)
    T = tracker.estimate(f.normal, f.depth, f.mask).T_ref_cur
    assert T.translation[2] == pytest.approx(-1e-4, abs=5e-6)


@pytest.mark.parametrize("noise_std, tol_mm, tol_deg", [(0.01, 0.02, 0.2), (0.03, 0.06, 0.5)])
def test_accuracy_with_noise(noise_std, tol_mm, tol_deg):
    rng = np.random.default_rng(7)
    ref = render(BIT, T_S_BIT, indentation_m=IND_M, noise_std=noise_std, rng=rng)
    tr = NormalFlowTracker()
    tr.set_reference(ref.normal, ref.depth, ref.mask)
    for pos, rpy in [([1e-3, 0, 0], [0, 0, 0]), ([0, -1e-3, 0], [0, 0, 5]),
                     ([1e-3, -1e-3, 0], [1, -1, 8])]:  # fmt: skip
        T_cur = SE3.from_rpy_deg(pos, rpy) @ T_S_BIT
        f = render(BIT, T_cur, indentation_m=IND_M, noise_std=noise_std, rng=rng)
        res = tr.estimate(f.normal, f.depth, f.mask)
        assert not res.lost_track
        e_mm, e_deg = _errors(res.T_ref_cur, contact_motion(T_S_BIT, T_cur, IND_M))
        assert e_mm < tol_mm and e_deg < tol_deg, (noise_std, pos, rpy, e_mm, e_deg)


def test_warm_start_tracks_a_fine_texture_through_a_long_slip():
    """A 1 mm knurl aliases single-shot beyond half a pitch; warm-starting follows it."""
    knurl_pin = CylinderShape(0.005, 0.06, Knurl(pitch_m=1e-3, depth_m=1.5e-4))
    T0 = SE3.from_translation([0.0, 0.0, 0.005]) @ SE3.from_rpy_deg([0, 0, 0], [0, 90, 0])
    ref = render(knurl_pin, T0, indentation_m=IND_M)
    tr = NormalFlowTracker()
    tr.set_reference(ref.normal, ref.depth, ref.mask)
    est = None
    for s in np.linspace(0.1, 1.0, 10):
        T_cur = SE3.from_rpy_deg([2e-3 * s, 0.5e-3 * s, 0], [0, 0, 6 * s]) @ T0
        f = render(knurl_pin, T_cur, indentation_m=IND_M)
        res = tr.estimate(f.normal, f.depth, f.mask, init=est)
        assert res.ok
        est = res.T_ref_cur
    e_mm, e_deg = _errors(est, contact_motion(T0, T_cur, IND_M))
    assert e_mm < 0.05 and e_deg < 0.2, (e_mm, e_deg)
    # The same final frame from the identity locks onto an aliased solution.
    cold = tr.estimate(f.normal, f.depth, f.mask)
    assert _errors(cold.T_ref_cur, contact_motion(T0, T_cur, IND_M))[0] > 0.2


def test_warm_start_needs_fewer_iterations(tracker):
    T_cur = SE3.from_rpy_deg([1e-3, 0, 0], [0, 0, 3]) @ T_S_BIT
    f = render(BIT, T_cur, indentation_m=IND_M)
    cold = tracker.estimate(f.normal, f.depth, f.mask)
    near = SE3.from_rpy_deg([0.98e-3, 0, 0], [0, 0, 2.9])
    warm = tracker.estimate(f.normal, f.depth, f.mask, init=near)
    assert warm.ok and warm.iterations < cold.iterations
    assert warm.T_ref_cur.distance(cold.T_ref_cur)[0] < 1e-5


def test_lost_track_when_the_object_slides_off_the_pad(tracker):
    T_cur = SE3.from_translation([0.0, 9e-3, 0.0]) @ T_S_BIT  # strip leaves the 15 mm pad
    f = render(BIT, T_cur, indentation_m=IND_M)
    res = tracker.estimate(f.normal, f.depth, f.mask)
    assert res.lost_track and not res.ok
    assert res.shared_pixels < 0.1 * tracker.n_reference_samples


def test_lost_track_when_contact_is_lost(tracker):
    init = SE3.from_translation([1e-4, 0, 0])
    f = render(BIT, SE3.from_translation([0, 0, 3e-3]) @ T_S_BIT, indentation_m=IND_M)
    res = tracker.estimate(f.normal, f.depth, f.mask, init=init)
    assert res.lost_track and not res.ok and res.shared_pixels == 0
    assert res.T_ref_cur.allclose(init)  # the guess is handed back untouched


def test_lost_track_threshold_is_configurable(ref_frame):
    T_cur = SE3.from_translation([0.0, 6.5e-3, 0.0]) @ T_S_BIT  # part of the strip leaves
    f = render(BIT, T_cur, indentation_m=IND_M)
    strict = NormalFlowTracker(min_shared_fraction=0.9)
    strict.set_reference(ref_frame.normal, ref_frame.depth, ref_frame.mask)
    loose = NormalFlowTracker(min_shared_fraction=0.0)
    loose.set_reference(ref_frame.normal, ref_frame.depth, ref_frame.mask)
    near = SE3.from_translation([0.0, 6.4e-3, 0.0])
    assert strict.estimate(f.normal, f.depth, f.mask, init=near).lost_track
    res = loose.estimate(f.normal, f.depth, f.mask, init=near)
    assert not res.lost_track
    assert res.shared_pixels < 0.9 * loose.n_reference_samples


def test_deterministic_for_a_seed(ref_frame):
    f = render(BIT, SE3.from_rpy_deg([5e-4, 0, 0], [0, 0, 2]) @ T_S_BIT, indentation_m=IND_M)
    out = []
    for _ in range(2):
        tr = NormalFlowTracker(seed=3)
        tr.set_reference(ref_frame.normal, ref_frame.depth, ref_frame.mask)
        out.append(tr.estimate(f.normal, f.depth, f.mask).T_ref_cur)
    assert out[0].allclose(out[1], atol=0.0)


def test_bad_inputs_raise_value_error(tracker, ref_frame):
    n, d, m = ref_frame.normal, ref_frame.depth, ref_frame.mask
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\)"):
        tracker.estimate(n[..., :2], d, m)
    with pytest.raises(ValueError, match="depth must have shape"):
        tracker.estimate(n, d[:-1], m)
    with pytest.raises(ValueError, match="mask must have shape"):
        tracker.estimate(n, d, m.T)
    with pytest.raises(ValueError, match="the reference has"):
        tracker.estimate(n[:-2], d[:-2], m[:-2])
    bad = n.copy()
    bad[100, 100, 0] = np.nan
    with pytest.raises(ValueError, match="normal contains NaN"):
        tracker.estimate(bad, d, m)
    bad_d = d.copy()
    bad_d[5, 5] = np.inf
    with pytest.raises(ValueError, match="depth contains NaN"):
        tracker.estimate(n, bad_d, m)
    with pytest.raises(ValueError, match="mask must be boolean"):
        tracker.estimate(n, d, m * 0.5)
    with pytest.raises(ValueError, match="init must be an SE3"):
        tracker.estimate(n, d, m, init=np.eye(4))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="set_reference"):
        NormalFlowTracker().estimate(n, d, m)
    empty = render(BIT, SE3.from_translation([0, 0, 3e-3]) @ T_S_BIT, indentation_m=IND_M)
    with pytest.raises(ValueError, match="touching the pad"):
        NormalFlowTracker().set_reference(empty.normal, empty.depth, empty.mask)
    # 0/1 integer masks are accepted.
    assert not tracker.estimate(n, d, m.astype(np.uint8)).lost_track


def test_the_noise_sampler_is_a_standard_normal_and_reproducible():
    z = standard_normal_f32(np.random.default_rng(3), 1_000_003).astype(float)
    assert z.shape == (1_000_003,) and z.flags.writeable
    assert abs(z.mean()) < 5e-3 and z.var() == pytest.approx(1.0, abs=5e-3)
    assert np.mean(z**3) == pytest.approx(0.0, abs=0.02)  # symmetric
    assert np.mean(z**4) == pytest.approx(3.0, abs=0.05)  # Gaussian kurtosis
    assert np.mean(np.abs(z) > 2.0) == pytest.approx(0.0455, abs=1.5e-3)  # its tails
    assert len(np.unique(z[:70_000])) > 40_000  # 65536 levels, not a handful
    again = standard_normal_f32(np.random.default_rng(3), 1_000_003).astype(float)
    np.testing.assert_array_equal(z, again)
    assert standard_normal_f32(np.random.default_rng(3), 0).size == 0


def test_normal_noise_off_the_contact_has_the_stated_spread():
    f = render(
        CylinderShape(0.004, 0.03),
        SE3.from_translation([0, 0, 0.1]),
        indentation_m=8e-4,
        noise_std=0.02,
        rng=np.random.default_rng(1),
    )
    assert not f.mask.any()  # nothing touches: the flat gel plus noise
    n = f.normal.reshape(-1, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)  # float32
    assert n[:, 0].std() == pytest.approx(0.02, rel=0.02)
    assert n[:, 1].std() == pytest.approx(0.02, rel=0.02)
    assert abs(np.corrcoef(n[:-1, 0], n[1:, 0])[0, 1]) < 0.02  # independent pixels


@pytest.mark.skipif(nf._sample_compiled is None, reason="the compiled sampler is not built")
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_compiled_sampler_computes_what_the_python_reference_does(dtype):
    """Random warps of 3000 samples over a noisy frame, some leaving the image."""
    rng = np.random.default_rng(5)
    H, W = GELSIGHT_MINI.shape
    normal = rng.normal(size=(H, W, 3)).astype(dtype)
    depth = rng.uniform(0.0, 1e-3, (H, W))
    mask = rng.uniform(size=(H, W)) < 0.7
    q = np.column_stack(
        [rng.uniform(-12, 12, 3000), rng.uniform(-9, 9, 3000), rng.normal(size=3000)]
    )
    inv_s = 1.0 / GELSIGHT_MINI.mm_per_pixel
    for k in range(20):
        R = SE3.from_rpy_deg([0, 0, 0], rng.normal(0, 5, 3)).rotation
        t = rng.normal(0.0, 1.0 + k / 4, 3)  # up to ~6 mm: part of the samples leave
        outs = []
        for fn in (nf._sample_python, nf._sample_compiled):
            p, v, d, sh = (
                np.empty((3000, 3)),
                np.empty((3000, 3)),
                np.empty(3000),
                np.empty(3000, bool),
            )
            m = fn(q, R, t, normal, mask, depth, H, W, inv_s, p, v, d, sh)
            outs.append((m, p, v, d, sh))
        (m0, *a), (m1, *b) = outs
        assert m0 == m1 and 0 < m0 < 3000
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_the_compiled_sampler_refuses_wrong_buffers():
    if nf._sample_compiled is None:
        pytest.skip("the compiled sampler is not built")
    H, W = 4, 5
    q = np.zeros((2, 3))
    args = [
        q,
        np.eye(3),
        np.zeros(3),
        np.zeros((H, W, 3)),
        np.ones((H, W), bool),
        None,
        H,
        W,
        1.0,
        np.empty((2, 3)),
        np.empty((2, 3)),
        np.empty(2),
        np.empty(2, bool),
    ]
    assert nf._sample_compiled(*args) == 2
    bad = list(args)
    bad[3] = np.zeros((H, W, 3), dtype=np.int32)
    with pytest.raises(TypeError, match="normal: unsupported item format"):
        nf._sample_compiled(*bad)
    bad = list(args)
    bad[9] = np.empty((1, 3))
    with pytest.raises(ValueError, match="p_out: 3 items, expected 6"):
        nf._sample_compiled(*bad)
