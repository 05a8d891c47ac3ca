"""The world builder: options, contacts, cavities cut physically, errors that say where."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from costream_runtime.sim.world_builder import (
    TIGHT_SOLIMP,
    TIGHT_SOLREF,
    SceneError,
    build_world,
)

MOUTH_Z = 0.06  # top face of the fixture below


def fixture(affordance: dict | None, size=(0.12, 0.12, 0.06)) -> dict:
    return {
        "id": "fixture",
        "class": "fixture",
        "fixed": True,
        "pose": {"pos": [0.55, 0.15, 0.03], "quat_wxyz": [1, 0, 0, 0]},
        "geometry": {"type": "box", "size": list(size)},
        "mass": 1.0,
        "affordances": [] if affordance is None else [affordance],
        "grasps": [],
    }


def bore(diameter: float, chamfer: float = 0.0015, depth: float = 0.04) -> dict:
    return {
        "id": "bore",
        "type": "bore",
        "pose": {"pos": [0, 0, 0.03], "quat_wxyz": [0, 1, 0, 0]},
        "diameter": diameter,
        "depth": depth,
        "chamfer": chamfer,
    }


def slot(width: float, length: float, depth: float, chamfer: float | None = None) -> dict:
    d = {
        "id": "slot",
        "type": "slot",
        "pose": {"pos": [0, 0, 0.03], "quat_wxyz": [0, 1, 0, 0]},
        "width": width,
        "length": length,
        "depth": depth,
    }
    if chamfer is not None:
        d["chamfer"] = chamfer
    return d


def peg(geometry: dict, z: float) -> dict:
    return {
        "id": "peg",
        "fixed": False,
        "pose": {"pos": [0.55, 0.15, z], "quat_wxyz": [1, 0, 0, 0]},
        "geometry": geometry,
        "mass": 0.03,
        "affordances": [],
        "grasps": [],
    }


def push_down(scene: dict, force_n: float = 8.0, t_s: float = 0.6) -> float:
    """Peg pushed by gravity + ``force_n`` (xfrc_applied); returns the depth of its bottom
    below the mouth, m."""
    model, info = build_world(scene, include_robot=False)
    data = mujoco.MjData(model)
    b = info.object_body_id["peg"]
    geom = scene["objects"][1]["geometry"]
    half_h = (geom["height"] if geom["type"] == "cylinder" else geom["size"][2]) / 2
    for _ in range(int(t_s / model.opt.timestep)):
        data.xfrc_applied[b, 2] = -force_n
        mujoco.mj_step(model, data)
    return MOUTH_Z - (data.xpos[b, 2] - half_h)


CYL_PEG = {"type": "cylinder", "radius": 0.004, "height": 0.06}


@pytest.mark.parametrize("chamfer", [0.0015, 0.0])
def test_peg_passes_bore_half_mm_larger(chamfer):
    scene = {"objects": [fixture(bore(0.0085, chamfer)), peg(CYL_PEG, MOUTH_Z + 0.032)]}
    depth = push_down(scene)
    assert depth == pytest.approx(0.04, abs=2e-4)  # reaches the floor of the blind hole


@pytest.mark.parametrize("chamfer", [0.0015, 0.0])
def test_peg_stops_at_bore_two_tenths_smaller(chamfer):
    scene = {"objects": [fixture(bore(0.0078, chamfer)), peg(CYL_PEG, MOUTH_Z + 0.032)]}
    depth = push_down(scene)
    assert depth < chamfer + 0.0015  # held at the mouth (the chamfer lets it sit 1-2 mm in)


def test_bore_floor_holds_and_through_hole_does_not():
    blind = {"objects": [fixture(bore(0.0085, depth=0.03)), peg(CYL_PEG, MOUTH_Z + 0.032)]}
    assert push_down(blind, force_n=30.0) == pytest.approx(0.03, abs=2e-4)
    through = {"objects": [fixture(bore(0.0085, depth=0.06)), peg(CYL_PEG, MOUTH_Z + 0.032)]}
    assert push_down(through) == pytest.approx(0.06, abs=2e-4)  # through, onto the floor


def test_slot_pocket_accepts_a_fitting_block_only():
    pocket = slot(0.0105, 0.0305, 0.02)
    block = {"type": "box", "size": [0.01, 0.03, 0.04]}
    ok = {"objects": [fixture(pocket), peg(block, MOUTH_Z + 0.022)]}
    assert push_down(ok) == pytest.approx(0.02, abs=2e-4)
    tight = copy.deepcopy(ok)
    tight["objects"][0]["affordances"][0]["width"] = 0.0098
    assert push_down(tight) < 0.002


def test_world_options_contacts_and_ids():
    scene = {"objects": [fixture(bore(0.0085)), peg(CYL_PEG, 0.2)]}
    model, info = build_world(scene)
    opt = model.opt
    assert opt.timestep == 0.001 and opt.iterations == 50 and opt.tolerance == 1e-8
    assert opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and opt.impratio == 10
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert not opt.disableflags & mujoco.mjtDisableBit.mjDSBL_MULTICCD
    tight = [*info.object_geom_ids["fixture"], *info.object_geom_ids["peg"], info.floor_geom_id]
    tight += list(info.robot.pad_geom_ids)
    for g in tight:
        np.testing.assert_allclose(model.geom_solref[g], TIGHT_SOLREF)
        np.testing.assert_allclose(model.geom_solimp[g], TIGHT_SOLIMP)
    for g in info.robot.pad_geom_ids:
        assert model.geom_priority[g] == 1 and model.geom_condim[g] == 4
        np.testing.assert_allclose(model.geom_friction[g], [1.0, 0.005, 0.0001])
    assert len(info.object_geom_ids["fixture"]) >= 16 + 1
    assert info.object_qposadr["fixture"] is None and info.object_qposadr["peg"] is not None
    assert model.body_mass[info.object_body_id["peg"]] == pytest.approx(0.03)
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "overview") >= 0
    assert model.nlight >= 1


def test_mesh_object_from_relative_path(tmp_path):
    verts = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in verts] + ["f " + " ".join(map(str, f)) for f in faces]
    (tmp_path / "cube.obj").write_text("\n".join(lines) + "\n")
    obj = peg({"type": "mesh", "path": "cube.obj", "scale": 0.01}, 0.5)
    model, info = build_world({"objects": [obj]}, base_dir=tmp_path, include_robot=False)
    data = mujoco.MjData(model)
    for _ in range(600):
        mujoco.mj_step(model, data)
    assert model.body_mass[info.object_body_id["peg"]] == pytest.approx(0.03)
    assert data.xpos[info.object_body_id["peg"], 2] == pytest.approx(0.01, abs=2e-4)  # on floor


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda s: s["objects"][0]["geometry"].update(type="torus"), "expected one of"),
        (lambda s: s["objects"][0]["affordances"][0].update(diameter=0.2), "does not fit"),
        (
            lambda s: s["objects"][0]["affordances"][0]["pose"].update(pos=[0, 0, 0.01]),
            "mouth must lie on a face",
        ),
        (
            lambda s: s["objects"][0]["affordances"][0]["pose"].update(
                quat_wxyz=[0.9238795, 0.3826834, 0, 0]
            ),
            "aligned",
        ),
        (lambda s: s["objects"][0].update(mass=-1), "mass"),
        (lambda s: s["objects"].append(copy.deepcopy(s["objects"][0])), "duplicate"),
        (
            lambda s: s["objects"][0].update(geometry={"type": "mesh", "path": "missing.obj"}),
            "does not exist",
        ),
    ],
)
def test_errors_name_the_object(mutate, match):
    scene = {"objects": [fixture(bore(0.0085))]}
    mutate(scene)
    with pytest.raises(SceneError, match=match) as e:
        build_world(scene, include_robot=False)
    assert "scene.objects" in str(e.value)


def test_slot_chamfer_guides_an_offset_block_in_and_keeps_the_slot_its_size():
    """A block 1 mm off the slot's axis (0.25 mm clearance a side) slides down a 1.5 mm 45°
    chamfer into the pocket; a block 1 mm wider than the slot stops in the chamfer."""
    pocket = slot(0.0105, 0.0105, 0.02, chamfer=0.0015)
    block = {"type": "box", "size": [0.01, 0.01, 0.04]}
    off = peg(block, MOUTH_Z + 0.0205)
    off["pose"]["pos"][0] += 0.001  # the slot frame's x is the world's x here
    chamfered = {"objects": [fixture(pocket), off]}
    assert push_down(chamfered, force_n=4.0, t_s=1.0) == pytest.approx(0.02, abs=3e-4)
    wide = copy.deepcopy(chamfered)
    wide["objects"][1]["geometry"]["size"] = [0.0115, 0.0115, 0.04]
    wide["objects"][1]["pose"]["pos"][0] -= 0.001
    assert push_down(wide, force_n=4.0, t_s=1.0) < 0.0015


def test_slot_chamfer_deeper_than_the_slot_is_refused():
    pocket = slot(0.0105, 0.0105, 0.002, chamfer=0.003)
    with pytest.raises(SceneError, match="chamfer"):
        build_world({"objects": [fixture(pocket)]}, include_robot=False)


def ray_depth(model: mujoco.MjModel, x: float, y: float, top_z: float = MOUTH_Z) -> float:
    """How far below ``top_z`` a vertical ray at world (x, y) first meets the built solid."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, dtype=np.int32)
    d = mujoco.mj_ray(model, data, np.array([x, y, top_z + 0.05]), np.array([0.0, 0.0, -1.0]),
                      None, 1, -1, geomid)  # fmt: skip
    return d - 0.05 if d >= 0 else np.inf


def test_two_slots_and_a_bore_in_one_box_are_each_cut_to_their_own_depth():
    """A motherboard-like box carries several cavities: each is cut in its own block, solid
    between them (rays down the mouths meet their floors; between them, the top face)."""
    a = slot(0.01, 0.03, 0.02) | {"id": "a", "pose": {"pos": [-0.03, 0, 0.03],
                                                        "quat_wxyz": [0, 1, 0, 0]}}  # fmt: skip
    b = slot(0.006, 0.05, 0.01) | {"id": "b", "pose": {"pos": [0.0, 0, 0.03],
                                                         "quat_wxyz": [0, 1, 0, 0]}}  # fmt: skip
    c = bore(0.0085, 0.0, 0.04) | {"id": "c", "pose": {"pos": [0.035, 0.02, 0.03],
                                                          "quat_wxyz": [0, 1, 0, 0]}}  # fmt: skip
    box = fixture(None)
    box["affordances"] = [a, b, c]
    model, _ = build_world({"objects": [box]}, include_robot=False)
    x0, y0 = 0.55, 0.15
    assert ray_depth(model, x0 - 0.03, y0 + 0.012) == pytest.approx(0.02, abs=1e-6)
    assert ray_depth(model, x0, y0 - 0.02) == pytest.approx(0.01, abs=1e-6)
    assert ray_depth(model, x0 + 0.035, y0 + 0.02) == pytest.approx(0.04, abs=1e-6)
    for x, y in ((x0 - 0.015, y0), (x0 + 0.015, y0 - 0.02), (x0 + 0.05, y0 - 0.05)):
        assert ray_depth(model, x, y) == pytest.approx(0.0, abs=1e-6)  # solid top face


def test_cavities_that_overlap_are_refused_naming_them():
    a = slot(0.01, 0.03, 0.02) | {"id": "a"}
    b = slot(0.01, 0.03, 0.02) | {"id": "b", "pose": {"pos": [0.008, 0, 0.03],
                                                        "quat_wxyz": [0, 1, 0, 0]}}  # fmt: skip
    box = fixture(None)
    box["affordances"] = [a, b]
    with pytest.raises(SceneError, match=r"cavities \['a', 'b'\].*overlap") as e:
        build_world({"objects": [box]}, include_robot=False)
    assert "scene.objects[0]" in str(e.value)


def test_a_slot_as_long_as_its_face_is_a_notch_open_at_both_ends():
    """A key notch through a flat part's edge: a horizontal ray through the notch passes the
    part; one beside it meets the edge; a chamfered notch is refused."""
    notch = {"id": "notch", "type": "slot", "width": 0.003, "length": 0.006, "depth": 0.002,
             "pose": {"pos": [0.02, 0.01, 0.0], "quat_wxyz": [0.5, -0.5, -0.5, 0.5]}}  # fmt: skip
    part = fixture(notch, size=(0.04, 0.04, 0.006))
    part["pose"]["pos"] = [0.0, 0.0, 0.1]
    model, _ = build_world({"objects": [part]}, include_robot=False)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, dtype=np.int32)

    def hit_x(y: float, z: float) -> float:  # where a ray along -x from x = 0.1 meets it
        d = mujoco.mj_ray(model, data, np.array([0.1, y, z]), np.array([-1.0, 0, 0]), None, 1,
                          -1, geomid)  # fmt: skip
        return 0.1 - d

    for z in (0.098, 0.1, 0.102):  # through the whole thickness
        assert hit_x(0.01, z) == pytest.approx(0.018, abs=1e-6)  # the notch's bottom
    assert hit_x(0.014, 0.1) == pytest.approx(0.02, abs=1e-6)  # the edge beside it
    notch["chamfer"] = 0.0005
    with pytest.raises(SceneError, match="notch"):
        build_world({"objects": [part]}, include_robot=False)


def cpu_socket(keys: list[str], chamfer: float = 0.0) -> dict:
    """A 40.6 mm square socket 1.2 mm deep, a key tab on each wall of ``keys`` (12 mm
    toward the socket frame's -y from the wall's middle)."""
    return {
        "id": "sock",
        "type": "socket",
        "width": 0.0406,
        "length": 0.0406,
        "depth": 0.0012,
        "chamfer": chamfer,
        "pose": {"pos": [0, 0, 0.03], "quat_wxyz": [0, 1, 0, 0]},
        "keys": [{"side": k, "offset": -0.012, "width": 0.002, "protrusion": 0.0015} for k in keys],
    }


def test_a_socket_is_a_pocket_with_its_key_tabs_standing_in_it():
    sock = cpu_socket(["+x"])
    model, _ = build_world({"objects": [fixture(sock)]}, include_robot=False)
    x0, y0 = 0.55, 0.15  # the socket frame is turned 180 deg about x: its y is the world's -y
    assert ray_depth(model, x0, y0) == pytest.approx(0.0012, abs=1e-6)  # the pocket's floor
    assert ray_depth(model, x0 + 0.0196, y0 + 0.012) == pytest.approx(0.0, abs=1e-6)  # the tab
    assert ray_depth(model, x0 + 0.0196, y0 - 0.012) == pytest.approx(0.0012, abs=1e-6)
    assert ray_depth(model, x0 - 0.0196, y0 + 0.012) == pytest.approx(0.0012, abs=1e-6)


def test_a_cpu_with_notches_goes_into_its_keyed_socket_one_way_round_only():
    """Physics: the notched package drops onto the floor when its notches meet the tabs, and
    stays on the tab (at the mouth) turned by 180 deg."""
    sock = cpu_socket(["+x", "-x"], chamfer=0.0005)
    notches = [
        {"id": "n1", "type": "slot", "width": 0.003, "length": 0.0045, "depth": 0.002,
         "pose": {"pos": [0.02, 0.012, 0], "quat_wxyz": [0.5, -0.5, -0.5, 0.5]}},
        {"id": "n2", "type": "slot", "width": 0.003, "length": 0.0045, "depth": 0.002,
         "pose": {"pos": [-0.02, 0.012, 0], "quat_wxyz": [0.5, -0.5, 0.5, -0.5]}},
    ]  # fmt: skip

    def drop(yaw_quat: list[float]) -> float:
        cpu = peg({"type": "box", "size": [0.04, 0.04, 0.0045]}, MOUTH_Z + 0.0025)
        cpu["pose"]["quat_wxyz"] = yaw_quat
        cpu["affordances"] = copy.deepcopy(notches)
        scene = {"objects": [fixture(sock), cpu]}
        model, info = build_world(scene, include_robot=False)
        data = mujoco.MjData(model)
        for _ in range(600):
            data.xfrc_applied[info.object_body_id["peg"], 2] = -2.0
            mujoco.mj_step(model, data)
        return MOUTH_Z - (data.xpos[info.object_body_id["peg"], 2] - 0.00225)

    assert drop([1, 0, 0, 0]) == pytest.approx(0.0012, abs=2e-4)  # seated on the floor
    assert drop([0, 0, 0, 1]) < 0.0005  # turned 180 deg: held up by the tabs


def _towel(pos=(0.5, 0.1, 0.002), yaw_deg=30.0) -> dict:
    h = np.radians(yaw_deg) / 2
    return {
        "id": "towel",
        "class": "towel",
        "pose": {"pos": list(pos), "quat_wxyz": [np.cos(h), 0.0, 0.0, np.sin(h)]},
        "geometry": {"type": "cloth", "size": [0.12, 0.1], "thickness": 0.004, "spacing": 0.01},
        "mass": 0.05,
        "grasps": [],
        "affordances": [],
    }


def test_a_cloth_is_a_flex_laid_flat_at_its_pose() -> None:
    from costream_plan.se3 import SE3
    from costream_runtime.sim.world_builder import fit_pose

    model, info = build_world({"objects": [_towel()]}, include_robot=False)
    c = info.cloths["towel"]
    assert "towel" not in info.object_body_id  # no rigid body of its own
    assert c.vert_num == 13 * 11 and model.nflex == 1
    assert np.allclose(c.rest_O.min(axis=0), [-0.06, -0.05, 0.0], atol=1e-9)
    assert np.allclose(c.rest_O.max(axis=0), [0.06, 0.05, 0.0], atol=1e-9)
    assert model.body_mass[c.body_ids].sum() == pytest.approx(0.05)
    assert model.flex_radius[c.flex_id] == pytest.approx(0.002)
    data = mujoco.MjData(model)
    for _ in range(300):  # it settles on the floor where it lies
        mujoco.mj_step(model, data)
    pts = data.flexvert_xpos[c.vert_adr : c.vert_adr + c.vert_num]
    T = fit_pose(c.rest_O, pts)
    want = SE3.from_pos_quat(_towel()["pose"]["pos"], _towel()["pose"]["quat_wxyz"])
    dp, da = T.distance(want)
    assert dp < 5e-4 and np.degrees(da) < 0.5
    # a folded cloth's frame: the best fit, not any one vertex
    half = pts[:, 0] > 0.5
    folded = pts.copy()
    folded[half, 2] += 0.01
    assert fit_pose(c.rest_O, folded).translation[2] == pytest.approx(
        pts[:, 2].mean() + 0.01 * half.mean(), abs=1e-9
    )


def test_a_fixed_cloth_is_refused() -> None:
    towel = _towel()
    towel["fixed"] = True
    with pytest.raises(SceneError, match="cannot be fixed"):
        build_world({"objects": [towel]}, include_robot=False)


def test_each_pad_shape_meets_its_counterparts():
    """The pads meet rigid parts as convex meshes and cloths as boxes (robot file): every
    world geom is touched by the mesh pads, no cloth is, and the box pads touch only cloths."""
    from costream_runtime.sim.world_builder import CLOTH_PAD_GEOMS, PAD_GEOMS

    towel = {
        "id": "towel",
        "class": "cloth",
        "pose": {"pos": [0.5, 0.2, 0.01], "quat_wxyz": [1, 0, 0, 0]},
        "geometry": {"type": "cloth", "size": [0.1, 0.1], "thickness": 0.002},
        "mass": 0.05,
    }
    scene = {"objects": [fixture(bore(0.0085)), peg(CYL_PEG, 0.2), towel]}
    model, info = build_world(scene)

    def touches(g: int, ctype: int, caff: int) -> bool:
        return bool(model.geom_contype[g] & caff or ctype & model.geom_conaffinity[g])

    mesh_pads = [model.geom(n).id for n in PAD_GEOMS]
    box_pads = [model.geom(n).id for n in CLOTH_PAD_GEOMS]
    assert all(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in mesh_pads)
    assert all(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX for g in box_pads)
    world = [*info.object_geom_ids["fixture"], *info.object_geom_ids["peg"], info.floor_geom_id]
    flex = info.cloths["towel"].flex_id
    fc, fa = int(model.flex_contype[flex]), int(model.flex_conaffinity[flex])
    for p in mesh_pads:
        assert all(touches(p, model.geom_contype[w], model.geom_conaffinity[w]) for w in world)
        assert not touches(p, fc, fa)
    for p in box_pads:
        assert touches(p, fc, fa)
        assert not any(touches(p, model.geom_contype[w], model.geom_conaffinity[w]) for w in world)
    # the rest of the robot still touches the world and the cloth (its links, the fingers)
    link = model.geom("panda_leftfinger_col").id
    assert touches(link, fc, fa)
    assert all(touches(link, model.geom_contype[w], model.geom_conaffinity[w]) for w in world)


def test_a_slender_free_part_gets_a_spin_inertia_floor_and_its_contacts_constants_follow():
    peg = {
        "id": "peg",
        "class": "peg",
        "pose": {"pos": [0.5, 0.0, 0.1], "quat_wxyz": [1, 0, 0, 0]},
        "geometry": {"type": "box", "size": [0.01, 0.01, 0.07]},
        "mass": 0.05,
    }
    cube = peg | {"id": "cube", "pose": {"pos": [0.3, 0.0, 0.1], "quat_wxyz": [1, 0, 0, 0]},
                  "geometry": {"type": "box", "size": [0.03, 0.03, 0.03]}}  # fmt: skip
    model, info = build_world({"objects": [peg, fixture(None), cube]}, include_robot=False)
    I = model.body_inertia[info.object_body_id["peg"]]
    tilt, spin = 0.05 * (0.01**2 + 0.07**2) / 12, 0.05 * 2 * 0.01**2 / 12
    assert pytest.approx([tilt, tilt, spin], rel=1e-6) == I  # true inertia, unchanged
    d = info.object_dofadr["peg"]
    arm = model.dof_armature[d : d + 6]
    assert arm[:5] == pytest.approx(0.0)  # nothing on the translation or the tilt
    assert arm[5] == pytest.approx(0.25 * tilt - spin, rel=1e-6)
    assert info.object_dofadr["fixture"] is None
    d = info.object_dofadr["cube"]
    assert not model.dof_armature[d : d + 6].any()  # a compact part keeps its inertia
    # the contacts' weights are recomputed from the floored mass matrix (mj_setConst): the
    # peg's rotational inverse weight is bounded by the floor, not set by 1 / spin (1.2e6)
    rot_weight = model.body_invweight0[info.object_body_id["peg"], 1]
    assert rot_weight < 1.0 / (0.25 * tilt) + 1.0 / tilt
