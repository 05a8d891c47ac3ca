"""One drawn variant of the pressing family: a spring-loaded push button in a housing,
pressed with the closed hand to a bounded force (the family's ``template``: the public
``press_button``).

Conventions as in examples/press_button: the button's frame is the cap's face at rest, z
pointing into the housing (the press axis); the housing stands flat or turned ``tilt_deg``
towards the robot base, on its lowest edge.
"""

from __future__ import annotations

import numpy as np

from costream_compiler.families.insertion import Variant, draw_sigma, source_text
from costream_compiler.families.quantities import choice, draw
from costream_compiler.families.schema import PressingFamily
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

HOUSING = [0.12, 0.12, 0.05]


def spring_bin(force_n: float) -> str:
    """The spring's force at the cap's stop."""
    return "<3N" if force_n < 3.0 else ">=3N"


def generate(f: PressingFamily, rng: np.random.Generator, header: str) -> Variant:
    """Draw one variant of ``f`` from ``rng``."""
    b = f.button
    diameter = round(draw(rng, b.diameter_m), 4)
    travel = round(draw(rng, b.travel_m), 4)
    stiffness = round(draw(rng, b.stiffness_npm), 1)
    out = round(draw(rng, b.stands_out_m), 4)
    press = round(draw(rng, b.press_depth_m), 4)
    axis = choice(rng, f.housing.axis)
    tilt = round(draw(rng, f.housing.tilt_deg), 2) if axis == "tilted" else 0.0
    x, y = round(draw(rng, f.fixture.x_m), 4), round(draw(rng, f.fixture.y_m), 4)
    yaw = round(facing_base_deg(x, y) + draw(rng, f.fixture.yaw_deg), 2)
    kind = choice(rng, f.geometry_source.kind)
    sig = draw_sigma(rng, f.geometry_source.sigma[kind])
    T_rot = rot_z(yaw) @ rot_y(-tilt)
    T_W_H = SE3.from_translation([x, y, lowest_centre_height(T_rot, HOUSING)]) @ T_rot
    cap = SE3.from_translation([0.0, 0.0, HOUSING[2] / 2 + out]) @ FLIP_X
    scene = (
        f"{header}"
        "# The table top is z = 0; the robot base sits at the world origin.\n"
        "objects:\n"
        "  - id: housing\n"
        "    class: fixture\n"
        "    fixed: true\n"
        f"    pose: {pose(T_W_H)}\n"
        f"    geometry: {{type: box, size: {vec(HOUSING)}}}\n"
        "    mass: 2.0\n"
        f"    geometry_source: {source_text(kind, sig)}\n"
        "    affordances:\n"
        "      # The cap's face at rest, z pointing into the housing (the press axis).\n"
        f"      - {{id: button, type: button, diameter: {num(diameter)}, travel: {num(travel)},\n"
        f"         stiffness: {num(stiffness, 1)}, pose: {pose(cap)}}}\n"
        + ROBOT_HOME.format(width="0.0").replace("robot:", "robot:  # the hand starts closed")
    )
    task = (
        f"{header}"
        "instruction: Press the push button.\n"
        f"platform: {f.platform}\n"
        "scene: scene.yaml\n"
        "template:\n"
        f"  name: {f.template}\n"
        f"  params: {{target: housing.button, press_depth_m: {num(press)}}}\n"
    )
    labels = {"axis": axis, "geometry_source": kind, "spring": spring_bin(stiffness * travel)}
    values = {
        "diameter_m": diameter,
        "travel_m": travel,
        "stiffness_npm": stiffness,
        "stands_out_m": out,
        "press_depth_m": press,
        "tilt_deg": tilt,
        "housing_xy_m": [x, y],
        "housing_sigma": list(sig),
    }
    return Variant({"task.yaml": task, "scene.yaml": scene}, labels, values)
