"""A meshless FR3 MJCF for the protocol-level simulator (``franka-sim``), from an FR3 URDF.

``franka-sim`` loads its physics model from ``$FR3_MJCF`` (else it downloads MuJoCo
Menagerie's ``franka_fr3_v2`` over the network, which fails offline). This writes the arm's
kinematic tree, link inertias and joint limits/damping from the URDF that ``franka-sim``
itself serves to libfranka (``franka_sim/models/fr3.urdf``, the hand-less FR3 of
``franka_description``), with no meshes: the simulator then has no self-collision geoms
(it says so and leaves that reflex off) and nothing to download.

``franka-sim`` reports the pose of the body ``<prefix>link7`` as the flange pose
(``O_T_EE`` with ``F_T_EE`` = identity); on the robot the flange is 0.107 m further along
joint 7's axis (the URDF's fixed ``joint8``). So link 7's body frame is put at the flange
(the same axis: joint 7 rotates about z either way; the inertia moves with it), and the
simulator's ``O_T_EE`` is the real robot's.

Usage::

    python -m costream_runtime.franka.fr3_mjcf FR3_URDF OUT.xml
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

#: joint armature (kg m^2): franka-sim servoes the arm with explicit joint-velocity gains of
#: up to 450 N m s/rad on qfrc_applied at a 1 ms step, which needs KV dt / I < 2 per joint
#: (with 0.1 the wrist joints oscillated with growing amplitude under a held pose)
ARMATURE = 0.3
PREFIX = "fr3_"


def _rpy_quat(rpy: list[float]) -> list[float]:
    """URDF roll-pitch-yaw (fixed axes x, y, z) as a quaternion w, x, y, z."""
    r, p, y = (0.5 * a for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def _rotate(q: list[float], v: list[float]) -> list[float]:
    """Rotate ``v`` by the unit quaternion ``q`` (w, x, y, z)."""
    w, x, y, z = q
    R = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return [sum(R[i][k] * v[k] for k in range(3)) for i in range(3)]


def _floats(text: str | None, n: int = 3) -> list[float]:
    return [float(v) for v in text.split()] if text else [0.0] * n


def _fmt(v: list[float]) -> str:
    return " ".join(f"{x:.10g}" for x in v)


def urdf_to_mjcf(urdf_text: str) -> str:
    """The MJCF text of the arm chain ``link0 .. link8`` of an FR3 URDF."""
    root = ET.fromstring(urdf_text)
    links = {link.get("name"): link for link in root.findall("link")}
    by_parent = {}
    for j in root.findall("joint"):
        child = j.find("child").get("link")
        if child.startswith("link") and child[4:].isdigit():
            by_parent[j.find("parent").get("link")] = j
    lines: list[str] = []

    flange_z = 0.0
    j8 = next((j for j in root.findall("joint") if j.find("child").get("link") == "link8"), None)
    if j8 is not None:
        flange_z = _floats(j8.find("origin").get("xyz"))[2]

    def inertial(name: str, indent: str, dz: float = 0.0) -> None:
        i = links[name].find("inertial")
        if i is None:
            return
        o = i.find("origin")
        t = i.find("inertia").attrib
        full = [float(t[k]) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
        pos = _floats(o.get("xyz") if o is not None else None)
        pos[2] -= dz
        lines.append(
            f'{indent}<inertial pos="{_fmt(pos)}"'
            f' mass="{float(i.find("mass").get("value")):.10g}" fullinertia="{_fmt(full)}"/>'
        )

    def body(name: str, depth: int) -> None:
        j = by_parent.get(name)
        if j is None:
            return
        child = j.find("child").get("link")
        ind = "  " * depth
        o = j.find("origin")
        pos, quat = _floats(o.get("xyz")), _rpy_quat(_floats(o.get("rpy")))
        dz = 0.0
        if child == "link7":  # its frame at the flange (see the module's note)
            dz = flange_z
            pos = [a + b for a, b in zip(pos, _rotate(quat, [0.0, 0.0, dz]), strict=True)]
        elif child == "link8":
            pos = [0.0, 0.0, 0.0]
        lines.append(f'{ind}<body name="{PREFIX}{child}" pos="{_fmt(pos)}" quat="{_fmt(quat)}">')
        inertial(child, ind + "  ", dz)
        if j.get("type") == "revolute":
            lim = j.find("limit")
            dyn = j.find("dynamics")
            damping = float(dyn.get("damping", 0.0)) if dyn is not None else 0.0
            lines.append(
                f'{ind}  <joint name="{PREFIX}{j.get("name")}" type="hinge"'
                f' axis="{_fmt(_floats(j.find("axis").get("xyz")))}"'
                f' range="{float(lim.get("lower")):.6g} {float(lim.get("upper")):.6g}"'
                f' limited="true" damping="{damping:.6g}" armature="{ARMATURE}"/>'
            )
        body(child, depth + 1)
        lines.append(f"{ind}</body>")

    lines.append('<mujoco model="fr3_meshless">')
    lines.append('  <compiler angle="radian" autolimits="true"/>')
    lines.append('  <option timestep="0.001" integrator="implicitfast"/>')
    lines.append("  <worldbody>")
    lines.append(f'    <body name="{PREFIX}link0">')
    inertial("link0", "      ")
    body("link0", 3)
    lines.append("    </body>")
    lines.append("  </worldbody>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m costream_runtime.franka.fr3_mjcf FR3_URDF OUT.xml", file=sys.stderr)
        return 2
    src, out = Path(args[0]), Path(args[1])
    if not src.is_file():
        print(f"error: no URDF at {src}", file=sys.stderr)
        return 2
    out.write_text(urdf_to_mjcf(src.read_text(encoding="utf-8")), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
