"""The simulated GelSight draws the held object's MuJoCo geometry and its declared surface.

Shapes come from real MuJoCo models (``shape_from_mujoco`` on compiled ``MjSpec``s); the
checks are analytic on known poses, with the gel blur off (``blur_sigma_px=0``) so the
depth is exactly the penetration ``max(0, d - h)``.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime.tactile.gelsight_sim import GELSIGHT_MINI, BoxShape, render
from costream_runtime.tactile.solids import ConvexMeshShape, shape_from_mujoco
from costream_runtime.tactile.surface import texture_from_surface

S_M = GELSIGHT_MINI.mm_per_pixel * 1e-3
X, Y = GELSIGHT_MINI.pixel_grid_m()
D_M = 0.5e-3  # indentation of the analytic checks
REPO = Path(__file__).resolve().parents[2]


def _body_shape(add_geoms, texture=None):
    """Compile a one-body MuJoCo model; ``add_geoms(spec, body)`` adds its geoms."""
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="part")
    body.add_freejoint()
    add_geoms(spec, body)
    model = spec.compile()
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "part")
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b]
    return shape_from_mujoco(model, geoms, texture)


def _flat(**kw):
    return render(blur_sigma_px=0.0, mask_threshold_m=1e-7, **kw)


def test_box_geom_face_is_a_rotated_rectangle_at_full_indentation():
    # A 8 x 6 x 4 mm box geom, offset and turned inside its body: the body pose is chosen
    # so the box's -z face lies on the gel, turned 30 deg about the gel normal.
    T_body_geom = SE3.from_rpy_deg([0.003, -0.002, 0.001], [0, 0, 10])

    def add(spec, body):
        pos, quat = T_body_geom.translation, T_body_geom.quat_wxyz
        box = mujoco.mjtGeom.mjGEOM_BOX
        body.add_geom(type=box, size=[0.004, 0.003, 0.002], pos=pos, quat=quat)

    shape = _body_shape(add)
    T_s_geom = SE3.from_rpy_deg([0.001, 0.0005, 0.002], [0, 0, 30])
    f = _flat(shape=shape, T_sensor_obj=T_s_geom @ T_body_geom.inverse(), indentation_m=D_M)
    # Pixels inside the rotated rectangle carry exactly the indentation, outside nothing.
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    u = c * (X - 0.001) + s * (Y - 0.0005)
    v = -s * (X - 0.001) + c * (Y - 0.0005)
    inside = (np.abs(u) < 0.004 - S_M) & (np.abs(v) < 0.003 - S_M)
    outside = (np.abs(u) > 0.004 + S_M) | (np.abs(v) > 0.003 + S_M)
    np.testing.assert_allclose(f.depth[inside], D_M, atol=1e-9)
    assert not f.depth[outside].any()
    assert f.mask.sum() * S_M**2 == pytest.approx(48e-6, rel=0.03)


def test_cylinder_geom_depth_follows_its_circular_section():
    r = 0.004

    def add(spec, body):  # axis along the body's x
        q = SE3.from_rpy_deg([0, 0, 0], [0, 90, 0]).quat_wxyz
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, 0.03], quat=q)

    shape = _body_shape(add)
    T = SE3.from_rpy_deg([0.0, 0.001, r], [0, 0, 0])  # axis along sensor x at y = 1 mm
    f = _flat(shape=shape, T_sensor_obj=T, indentation_m=D_M)
    dy = Y - 0.001
    h = np.where(np.abs(dy) < r, r - np.sqrt(np.maximum(r * r - dy * dy, 0.0)), np.inf)
    np.testing.assert_allclose(f.depth, np.maximum(D_M - h, 0.0), atol=1e-9)
    width_m = f.mask[:, 160].sum() * S_M
    assert width_m == pytest.approx(2 * np.sqrt(r * r - (r - D_M) ** 2), abs=2 * S_M)  # chord


def _pyramid_vertices(half_m: float, height_m: float) -> np.ndarray:
    """Square pyramid, apex at the origin pointing down (-z), base ``height_m`` above."""
    base = [[sx * half_m, sy * half_m, height_m] for sx in (-1, 1) for sy in (-1, 1)]
    return np.array([[0.0, 0.0, 0.0], *base])


def test_mesh_geom_pyramid_apex_gives_square_contours():
    half, height = 0.005, 0.005  # 45 deg faces
    verts = _pyramid_vertices(half, height)

    def add(spec, body):
        spec.add_mesh(name="pyr", uservert=verts.ravel().tolist())
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="pyr")

    # MuJoCo re-centres the mesh on its centroid and principal axes and places it with
    # geom_pos/geom_quat: in the body frame the apex is still at the origin.
    shape = _body_shape(add)
    f = _flat(shape=shape, T_sensor_obj=SE3.identity(), indentation_m=D_M)
    expected = np.maximum(D_M - np.maximum(np.abs(X), np.abs(Y)), 0.0)
    np.testing.assert_allclose(f.depth, expected, atol=1e-9)
    assert f.depth.max() == pytest.approx(D_M, abs=S_M)


def test_convex_mesh_of_a_box_renders_as_the_box_at_any_pose():
    size = (0.012, 0.008, 0.006)
    corners = [[sx * size[0] / 2, sy * size[1] / 2, sz * size[2] / 2]
               for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]  # fmt: skip
    mesh, box = ConvexMeshShape(np.array(corners)), BoxShape(size)
    assert mesh.n_faces == 6
    T = SE3.from_rpy_deg([0.001, -0.001, 0.0028], [4, -3, 25])
    a = render(box, T, indentation_m=D_M)
    b = render(mesh, T, indentation_m=D_M)
    assert a.mask.sum() > 1000
    np.testing.assert_allclose(a.depth, b.depth, atol=1e-12)


def test_grip_force_sets_the_indentation_by_the_gel_model():
    rod = _body_shape(
        lambda spec, body: body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.004, 0.03],
            quat=SE3.from_rpy_deg([0, 0, 0], [0, 90, 0]).quat_wxyz,
        )
    )  # fmt: skip
    T_rod = SE3.from_translation([0.0, 0.0, 0.004])
    k = GELSIGHT_MINI.gel_stiffness_n_per_m3
    frames = [_flat(shape=rod, T_sensor_obj=T_rod, grip_force_n=F) for F in (20.0, 60.0)]
    for F, f in zip((20.0, 60.0), frames, strict=True):
        # Winkler gel: the force is the stiffness times the displaced volume.
        assert k * f.depth.sum() * S_M**2 == pytest.approx(F, rel=1e-6)
    assert frames[0].indentation_m < frames[1].indentation_m
    assert frames[1].indentation_m == pytest.approx(0.8e-3, rel=0.05)  # the calibration
    # A flat face over the whole window spreads the same force and sinks much less.
    slab = BoxShape((0.04, 0.03, 0.01))
    f = _flat(shape=slab, T_sensor_obj=SE3.from_translation([0, 0, 0.005]), grip_force_n=60.0)
    assert f.mask.all()
    assert f.indentation_m == pytest.approx(60.0 / (k * 0.0634e-3**2 * f.mask.size), rel=1e-6)


# ---- declared surface ---------------------------------------------------------------------
def _interior_relief_m(f) -> float:
    """Peak-to-peak depth in the middle of a flat face's contact (relief only)."""
    d = f.depth[80:160, 100:220]
    return float(d.max() - d.min())


@pytest.mark.parametrize(
    "surface",
    [
        {"relief": "knurl", "amplitude_mm": 0.15, "period_mm": 1.0},
        {"relief": "grain", "amplitude_mm": 0.1, "period_mm": 1.5, "seed": 3},
    ],
)
def test_declared_relief_appears_and_an_undeclared_one_does_not(surface):
    def add(spec, body):
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.015, 0.005])

    T = SE3.from_translation([0.0, 0.0, 0.005])
    plain = render(_body_shape(add, texture_from_surface(None)), T, indentation_m=0.3e-3)
    smooth = render(_body_shape(add, texture_from_surface({"relief": "smooth"})), T,
                    indentation_m=0.3e-3)  # fmt: skip
    rough = render(_body_shape(add, texture_from_surface(surface)), T, indentation_m=0.3e-3)
    assert _interior_relief_m(plain) < 1e-9 and _interior_relief_m(smooth) < 1e-9
    amp_m = surface["amplitude_mm"] * 1e-3
    assert _interior_relief_m(rough) > 0.5 * amp_m
    assert rough.depth.max() <= 0.3e-3 + 1e-12  # relief only removes material


def test_drill_scene_flutes_come_from_the_plan_surface(tmp_path):
    from typer.testing import CliRunner

    from costream_compiler.cli import app
    from costream_runtime.reactive import tactile_shape
    from costream_runtime.sim.mujoco_backend import MujocoBackend

    out = tmp_path / "plan.json"
    res = CliRunner().invoke(
        app, ["compile", str(REPO / "examples/drill_insertion/task.yaml"), "-o", str(out)]
    )
    assert res.exit_code == 0, res.output
    plan = json.loads(out.read_text())
    backend = MujocoBackend(plan["scene"])
    bit = next(o for o in plan["scene"]["objects"] if o["id"] == "drill_bit")
    assert bit["surface"]["relief"] == "flutes"
    T = SE3.from_rpy_deg([0.0, 0.02, 0.004], [90.0, 0.0, 0.0])  # fluted part on the pad
    fluted = render(tactile_shape(backend, bit), T, indentation_m=0.8e-3, blur_sigma_px=0.0)
    plain = render(tactile_shape(backend, {**bit, "surface": None}), T, indentation_m=0.8e-3,
                   blur_sigma_px=0.0)  # fmt: skip
    # The smooth rod's depth is constant along its axis (image rows); the flutes' is not.
    along = lambda f: np.ptp(f.depth[20:220, 160])  # noqa: E731
    assert along(plain) < 1e-9
    assert along(fluted) > 0.05e-3  # of the 0.25 mm declared


def test_unsupported_geom_and_relief_are_named():
    def add(spec, body):
        body.add_geom(name="ell", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[0.01, 0.01, 0.02])

    with pytest.raises(ValueError, match=r"ell: geom type mjGEOM_ELLIPSOID .* supported: box"):
        _body_shape(add)
    with pytest.raises(ValueError, match="expected one of"):
        texture_from_surface({"relief": "dimples"})
