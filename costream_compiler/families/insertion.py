"""One drawn variant of the insertion family: an ordinary ``task.yaml`` (the family's
``template``: the public ``peg_insertion``) and ``scene.yaml``, as a user would write them,
and its class labels.

Conventions (as the examples state them): the cavity's frame sits at the mouth with z into
the cavity; the part's tip frame at its leading end with z out of the tip; the grasp frame
is the TCP in the part frame with TCP z down the part. The part's x is its long side (a
slot's width runs along the cavity's x), the fingers close along its y.

The fixture is a block whose face carries the cavity: its top face (axis ``vertical``), its
top face with the block turned ``tilt_deg`` towards the robot base and standing on its lowest
edge (``tilted``), or the face towards the base of a taller block (``horizontal``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from costream_compiler.families.quantities import choice, draw
from costream_compiler.families.schema import (
    GRASP_FROM_TOP_M,
    InsertionFamily,
    Sigma,
)
from costream_compiler.families.yaml_text import (
    FLIP_X,
    ROBOT_HOME,
    facing_base_deg,
    lowest_centre_height,
    num,
    pose,
    rot_y,
    rot_z,
    vec,
)
from costream_plan.se3 import SE3

#: the lowest mass the sim's rigid parts are given, kg
_MIN_MASS = 1e-3


@dataclass(frozen=True)
class Variant:
    """A generated task folder: its files and its class labels (and the drawn numbers)."""

    files: dict[str, str]
    labels: dict[str, str]
    values: dict[str, Any]


def chamfer_bin(c: float) -> str:
    if c < 1e-5:
        return "sharp"
    return "0-1mm" if c <= 0.001 + 1e-9 else "1-2mm" if c <= 0.002 + 1e-9 else ">2mm"


def clearance_bin(c: float) -> str:
    if c < 0.0001:
        return "<0.1mm"
    return "0.1-0.25mm" if c < 0.00025 else ">=0.25mm"


def draw_sigma(rng: np.random.Generator, s: Sigma) -> tuple[float, float]:
    return round(draw(rng, s.pose_sigma_m), 6), round(draw(rng, s.pose_sigma_deg), 3)


def source_text(kind: str, sig: tuple[float, float]) -> str:
    return f"{{kind: {kind}, pose_sigma_m: {num(sig[0])}, pose_sigma_deg: {num(sig[1], 3)}}}"


def _cavity_dims(shape: str, fx: float, fy: float, clr: float) -> str:
    """The cavity's dimensions as scene fields (bore for a cylinder, else a slot)."""
    if shape == "cylinder":
        return f"type: bore, diameter: {num(fx + clr)}"
    return f"type: slot, width: {num(fx + clr)}, length: {num(fy + clr)}"


def place_apart(
    rng: np.random.Generator,
    xq: object,
    yq: object,
    other_xy: np.ndarray,
    min_dist: float,
    what: str = "pickup",
) -> np.ndarray:
    """An (x, y) drawn from ``xq``, ``yq`` at least ``min_dist`` from ``other_xy``."""
    for _ in range(200):
        p = np.array([draw(rng, xq), draw(rng, yq)])  # type: ignore[arg-type]
        if np.linalg.norm(p - other_xy) >= min_dist:
            return p
    raise ValueError(
        f"{what}.x_m / {what}.y_m: 200 draws found no place {min_dist:.3f} m from the fixture "
        "(the two areas overlap)"
    )


def generate(f: InsertionFamily, rng: np.random.Generator, header: str) -> Variant:
    """Draw one variant of ``f`` from ``rng``."""
    p, cav = f.part, f.cavity
    shape = choice(rng, p.shape)
    width = draw(rng, p.width_m)
    if shape == "cylinder" or shape == "square_box":
        fx = fy = width
    elif shape == "rect_box":
        fx, fy = width * draw(rng, p.rect_aspect), width
    else:
        assert p.plug is not None  # checked when the family was loaded
        fx, fy = draw(rng, p.plug.width_m), draw(rng, p.plug.thickness_m)
    fx, fy = round(fx, 5), round(fy, 5)
    length = round(draw(rng, p.length_m), 4)
    mass = round(max(_MIN_MASS, draw(rng, p.mass_kg)), 4)
    clr = round(draw(rng, cav.clearance_m), 5)
    chamfer = round(draw(rng, cav.chamfer_m), 5)
    depth = round(draw(rng, cav.depth_m), 4)
    cav_depth = round(depth + draw(rng, cav.floor_m), 4)
    axis = choice(rng, cav.axis)
    tilt = round(draw(rng, cav.tilt_deg), 2) if axis == "tilted" else 0.0
    mouth_h = round(draw(rng, cav.mouth_height_m), 4) if axis == "horizontal" else 0.0
    x, y = round(draw(rng, f.fixture.x_m), 4), round(draw(rng, f.fixture.y_m), 4)
    yaw = round(facing_base_deg(x, y) + draw(rng, f.fixture.yaw_deg), 2)
    kind = choice(rng, f.geometry_source.kind)
    fix_sig = draw_sigma(rng, f.geometry_source.sigma[kind])
    source = choice(rng, f.pickup.source)
    part_sig = draw_sigma(rng, f.pickup.part_sigma)

    # ---- the fixture: a block with the cavity in one face
    span = max(fx, fy) + 2 * chamfer + clr
    side = round(max(0.08, span + 0.04), 4)
    if axis == "horizontal":
        block = [round(max(0.05, cav_depth + 0.015), 4), side, round(mouth_h + side / 2, 4)]
        T_rot = rot_z(yaw)
        T_O_A = SE3.from_translation([-block[0] / 2, 0.0, mouth_h - block[2] / 2]) @ rot_y(90.0)
    else:
        block = [side, side, round(max(0.05, cav_depth + 0.015), 4)]
        T_rot = rot_z(yaw) @ rot_y(-tilt)
        T_O_A = SE3.from_translation([0.0, 0.0, block[2] / 2]) @ FLIP_X
    T_W_F = SE3.from_translation([x, y, lowest_centre_height(T_rot, block)]) @ T_rot
    cavity_line = (
        f"      - {{id: cavity, {_cavity_dims(shape, fx, fy, clr)}, depth: {num(cav_depth)},\n"
        f"         chamfer: {num(chamfer)}, pose: {pose(T_O_A)}}}\n"
    )

    # ---- the part and where it is picked up
    if shape == "cylinder":
        geom = f"{{type: cylinder, radius: {num(fx / 2)}, height: {num(length)}}}"
    else:
        geom = f"{{type: box, size: {vec([fx, fy, length])}}}"
    grasp = SE3.from_translation([0.0, 0.0, length / 2 - GRASP_FROM_TOP_M]) @ FLIP_X
    tip = SE3.from_translation([0.0, 0.0, -length / 2]) @ FLIP_X
    holder_text = ""
    predicates = ["  - {relation: clear, args: [fixture]}\n"]
    fixture_reach = math.hypot(block[0], block[1]) / 2
    if source == "holder":
        hc = round(draw(rng, f.pickup.holder_clearance_m), 5)
        hd = round(draw(rng, f.pickup.holder_depth_m), 4)
        hside = round(max(0.06, max(fx, fy) + hc + 0.03), 4)
        hh = round(hd + 0.01, 4)
        hxy = place_apart(
            rng, f.pickup.x_m, f.pickup.y_m, np.array([x, y]), fixture_reach + hside * 0.75 + 0.05
        )
        hyaw = round(facing_base_deg(*hxy) + draw(rng, f.pickup.yaw_deg), 2)
        T_W_H = SE3.from_translation([round(hxy[0], 4), round(hxy[1], 4), hh / 2]) @ rot_z(hyaw)
        seat = SE3.from_translation([0.0, 0.0, hh / 2]) @ FLIP_X
        T_W_P = T_W_H @ SE3.from_translation([0.0, 0.0, hh / 2 - hd + length / 2])
        chamfer_h = " chamfer: 0.001," if shape == "cylinder" else ""
        holder_text = (
            "  - id: holder\n"
            "    class: holder\n"
            "    fixed: true\n"
            f"    pose: {pose(T_W_H)}\n"
            f"    geometry: {{type: box, size: {vec([hside, hside, hh])}}}\n"
            "    mass: 1.0\n"
            "    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0005, "
            "pose_sigma_deg: 0.2}\n"
            "    affordances:\n"
            "      # The seat the part stands in: frame at its mouth, z into it.\n"
            f"      - {{id: seat, {_cavity_dims(shape, fx, fy, hc)}, depth: {num(hd)},"
            f"{chamfer_h}\n         pose: {pose(seat)}}}\n"
        )
        predicates.insert(0, "  - {relation: in, args: [part, holder]}\n")
    else:
        hc = hd = 0.0
        pxy = place_apart(rng, f.pickup.x_m, f.pickup.y_m, np.array([x, y]), fixture_reach + 0.08)
        pyaw = round(facing_base_deg(*pxy) + draw(rng, f.pickup.yaw_deg), 2)
        T_W_P = SE3.from_translation([round(pxy[0], 4), round(pxy[1], 4), length / 2]) @ rot_z(pyaw)
    part_text = (
        "  - id: part\n"
        "    class: peg\n"
        f"    pose: {pose(T_W_P)}\n"
        f"    geometry: {geom}\n"
        f"    mass: {num(mass)}\n"
        f"    geometry_source: {source_text('estimated', part_sig)}\n"
        "    grasps:\n"
        f"      # TCP {num(GRASP_FROM_TOP_M * 1000, 1)} mm below the part's top end, TCP z "
        "pointing down the part.\n"
        f"      - {{id: shank, pose: {pose(grasp)}}}\n"
        "    affordances:\n"
        "      # Tip frame at the part's lower end, z pointing out of the tip.\n"
        f"      - {{id: tip, type: tip, pose: {pose(tip)}}}\n"
    )
    fixture_text = (
        "  - id: fixture\n"
        "    class: fixture\n"
        "    fixed: true\n"
        f"    pose: {pose(T_W_F)}\n"
        f"    geometry: {{type: box, size: {vec(block)}}}\n"
        "    mass: 2.0\n"
        f"    geometry_source: {source_text(kind, fix_sig)}\n"
        "    affordances:\n"
        "      # The cavity: frame at the mouth, z pointing into it.\n" + cavity_line
    )
    scene = (
        f"{header}"
        "# The table top is z = 0; the robot base sits at the world origin.\n"
        "objects:\n"
        + fixture_text
        + holder_text
        + part_text
        + "predicates:\n"
        + "".join(predicates)
        + ROBOT_HOME.format(width="0.08")
    )
    task = (
        f"{header}"
        "instruction: Insert the part into the cavity in the fixture.\n"
        f"platform: {f.platform}\n"
        "scene: scene.yaml\n"
        "template:\n"
        f"  name: {f.template}\n"
        "  params:\n"
        "    object: part\n"
        "    grasp: part.shank\n"
        "    tool: part.tip\n"
        "    target: fixture.cavity\n"
        f"    depth_m: {num(depth)}\n"
        f"    residual_bounds: {f.residual_bounds}\n"
    )
    labels = {
        "shape": shape,
        "chamfer": chamfer_bin(chamfer),
        "clearance": clearance_bin(clr),
        "axis": axis,
        "geometry_source": kind,
        "pickup": source,
    }
    values = {
        "part_size_m": [fx, fy, length],
        "mass_kg": mass,
        "clearance_m": clr,
        "chamfer_m": chamfer,
        "depth_m": depth,
        "cavity_depth_m": cav_depth,
        "tilt_deg": tilt,
        "mouth_height_m": mouth_h,
        "fixture_xy_m": [x, y],
        "fixture_yaw_deg": yaw,
        "fixture_sigma": list(fix_sig),
        "part_sigma": list(part_sig),
        "holder_clearance_m": hc,
        "holder_depth_m": hd,
    }
    return Variant({"task.yaml": task, "scene.yaml": scene}, labels, values)
