"""One drawn variant of the placement family: an object standing on the table, picked from
above and set down on a round or square support (the family's ``template``: the public
``pick_place``).

Conventions as in examples/cup_to_plate: the grasp is the TCP in the object frame, TCP z
down the object's axis, 15 mm below its top; the foot frame at the centre of its bottom
face, z out of it; the target's top face frame at its centre, z into the target.
"""

from __future__ import annotations

import numpy as np

from costream_compiler.families.insertion import Variant, draw_sigma, place_apart, source_text
from costream_compiler.families.quantities import choice, draw
from costream_compiler.families.schema import GRASP_FROM_TOP_M, PlacementFamily
from costream_compiler.families.yaml_text import (
    FLIP_X,
    ROBOT_HOME,
    facing_base_deg,
    num,
    pose,
    rot_z,
    vec,
)
from costream_plan.se3 import SE3


def generate(f: PlacementFamily, rng: np.random.Generator, header: str) -> Variant:
    """Draw one variant of ``f`` from ``rng``."""
    o, t = f.object, f.target
    shape = choice(rng, o.shape)
    width = round(draw(rng, o.width_m), 4)
    height = round(draw(rng, o.height_m), 4)
    mass = round(draw(rng, o.mass_kg), 4)
    force = round(draw(rng, o.grasp_force_n), 1)
    target = choice(rng, t.shape)
    tw = round(draw(rng, t.width_m), 4)
    tt = round(draw(rng, t.thickness_m), 4)
    x, y = round(draw(rng, f.fixture.x_m), 4), round(draw(rng, f.fixture.y_m), 4)
    yaw = round(facing_base_deg(x, y) + draw(rng, f.fixture.yaw_deg), 2)
    kind = choice(rng, f.geometry_source.kind)
    sig = draw_sigma(rng, f.geometry_source.sigma[kind])
    oxy = place_apart(rng, o.x_m, o.y_m, np.array([x, y]), tw / 2 + width + 0.04, "object")
    oyaw = round(facing_base_deg(*oxy) + draw(rng, f.fixture.yaw_deg), 2)

    T_W_T = SE3.from_translation([x, y, tt / 2]) @ rot_z(yaw)
    top = SE3.from_translation([0.0, 0.0, tt / 2]) @ FLIP_X
    if target == "round":
        tgeom = f"{{type: cylinder, radius: {num(tw / 2)}, height: {num(tt)}}}"
        tdims = f"diameter: {num(tw)}"
    else:
        tgeom = f"{{type: box, size: {vec([tw, tw, tt])}}}"
        tdims = f"width: {num(tw)}, length: {num(tw)}"
    if shape == "cylinder":
        ogeom = f"{{type: cylinder, radius: {num(width / 2)}, height: {num(height)}}}"
    else:
        ogeom = f"{{type: box, size: {vec([width, width, height])}}}"
    T_W_O = SE3.from_translation([round(oxy[0], 4), round(oxy[1], 4), height / 2]) @ rot_z(oyaw)
    grasp = SE3.from_translation([0.0, 0.0, height / 2 - GRASP_FROM_TOP_M]) @ FLIP_X
    foot = SE3.from_translation([0.0, 0.0, -height / 2]) @ FLIP_X
    scene = (
        f"{header}"
        "# The table top is z = 0; the robot base sits at the world origin.\n"
        "objects:\n"
        "  - id: target\n"
        "    class: support\n"
        "    fixed: true\n"
        f"    pose: {pose(T_W_T)}\n"
        f"    geometry: {tgeom}\n"
        "    mass: 0.4\n"
        f"    geometry_source: {source_text(kind, sig)}\n"
        "    affordances:\n"
        "      # The top face: frame at its centre, z pointing into the target.\n"
        f"      - {{id: top, type: surface, {tdims}, pose: {pose(top)}}}\n"
        "  - id: item\n"
        "    class: item\n"
        f"    pose: {pose(T_W_O)}\n"
        f"    geometry: {ogeom}\n"
        f"    mass: {num(mass)}\n"
        "    geometry_source: {kind: estimated, pose_sigma_m: 0.002, pose_sigma_deg: 1.0}\n"
        "    grasps:\n"
        "      # From above, 15 mm below the top; TCP z down the object's axis.\n"
        f"      - {{id: body, pose: {pose(grasp)}, force_n: {num(force, 1)}}}\n"
        "    affordances:\n"
        "      # The foot: frame at the centre of the bottom face, z pointing out of it.\n"
        f"      - {{id: foot, type: tip, pose: {pose(foot)}}}\n"
        "predicates:\n"
        "  - {relation: clear, args: [target]}\n" + ROBOT_HOME.format(width="0.08")
    )
    task = (
        f"{header}"
        "instruction: Put the item on the target.\n"
        f"platform: {f.platform}\n"
        "scene: scene.yaml\n"
        "template:\n"
        f"  name: {f.template}\n"
        "  params: {object: item, grasp: item.body, target: target.top, tool: item.foot}\n"
    )
    labels = {"shape": shape, "target": target, "geometry_source": kind}
    values = {
        "object_size_m": [width, height],
        "mass_kg": mass,
        "grasp_force_n": force,
        "target_size_m": [tw, tt],
        "target_xy_m": [x, y],
        "target_sigma": list(sig),
    }
    return Variant({"task.yaml": task, "scene.yaml": scene}, labels, values)
