"""Is a plan's Scene Summary one the simulated world can build, and from the plan alone?

A plan's scene objects keep the scene schema's extensible parameters (``geometry``,
``mass``, affordance dimensions) as free JSON (:class:`costream_plan.model.SceneRecord`), so
a resealed plan can carry a geometry type ``teapot``, a size of ``1e9`` or a diameter
``"wide"``; and a ``mesh`` may name a file, which the world builder would open. This module
refuses each of them before any motion, one line per field:

* a geometry type the world builder makes (:data:`GEOMETRY_TYPES`), with the fields it
  reads, each a finite number inside the bounds table of the task schema
  (``costream_compiler/schema/bounds.py``; the figures are restated here because the
  runtime imports nothing from the compiler, and ``tests/runtime/test_plan_content.py``
  checks that they agree);
* a mesh carries its vertices (``geometry.vertices``, as the compiler inlines them): a plan
  names no file, so a mesh with only a ``path`` is refused and no file is ever opened;
  the scaled mesh's extent is inside the bounds table;
* masses, object poses (unit quaternions, positions within reach of the table) and the
  dimensions of cavities and buttons (finite, inside the bounds), cavities cut into boxes.
"""

from __future__ import annotations

import math
from typing import Any

from costream_plan.model import Plan

GEOMETRY_TYPES = ("box", "cylinder", "sphere", "mesh", "cloth")
CAVITY_TYPES = ("bore", "slot", "socket")
# --- the bounds table (costream_compiler/schema/bounds.py) ---
MAX_POSITION_M = 3.0
MIN_SIZE_M = 1e-4
MAX_SIZE_M = 2.0
MIN_MASS_KG = 1e-4
MAX_MASS_KG = 20.0
MAX_STIFFNESS_NPM = 1e6
MIN_MESH_SCALE = 1e-3
MAX_MESH_SCALE = 1e3
#: at most this many vertices per mesh (costream_compiler/mesh_inline.py)
MAX_MESH_VERTICES = 20_000
#: the cloth's sheet: thickness and grid pitch ranges (costream_compiler/schema/scene.py)
CLOTH_THICKNESS_M = (0.001, 0.02)
CLOTH_SPACING_M = (0.004, 0.1)
#: affordance dimensions the world builder reads, with their ranges
_AFF_DIMS: dict[str, tuple[float, float]] = {
    "diameter": (MIN_SIZE_M, MAX_SIZE_M),
    "depth": (MIN_SIZE_M, MAX_SIZE_M),
    "width": (MIN_SIZE_M, MAX_SIZE_M),
    "length": (MIN_SIZE_M, MAX_SIZE_M),
    "travel": (MIN_SIZE_M, MAX_SIZE_M),
    "switch_at": (MIN_SIZE_M, MAX_SIZE_M),
    "chamfer": (0.0, MAX_SIZE_M),
    "stiffness": (1e-12, MAX_STIFFNESS_NPM),
}
_CAVITY_NEEDS = {"bore": ("diameter", "depth"), "slot": ("width", "length", "depth")}
_CAVITY_NEEDS["socket"] = _CAVITY_NEEDS["slot"]


def is_number(v: Any) -> bool:
    """A finite JSON number (``True`` is not one)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def short(v: Any, n: int = 40) -> str:
    """A value for a message: its JSON-ish text, at most ``n`` characters, escaped."""
    s = v if isinstance(v, str) else repr(v)
    s = s if len(s) <= n else s[: n - 1] + "…"
    return s.encode("unicode_escape").decode("ascii") if not s.isprintable() else s


class _Out:
    def __init__(self) -> None:
        self.problems: list[str] = []

    def add(self, text: str) -> None:
        self.problems.append(text)

    def number(self, path: str, v: Any, lo: float, hi: float, unit: str = " m") -> bool:
        if not is_number(v):
            self.add(f"{path} = {short(v)}: expected a finite number")
            return False
        if not lo <= v <= hi:
            self.add(f"{path} = {v:.6g}{unit} is outside [{lo:g}, {hi:g}]{unit}")
            return False
        return True

    def vector(self, path: str, v: Any, n: int, lo: float, hi: float, unit: str = " m") -> bool:
        if not isinstance(v, list | tuple) or len(v) != n:
            self.add(f"{path} = {short(v)}: expected a list of {n} numbers")
            return False
        return all([self.number(f"{path}[{i}]", x, lo, hi, unit) for i, x in enumerate(v)])


def mesh_half_extent(geom: dict[str, Any]) -> list[float] | None:
    """Half extents (m, after scale) of a mesh's vertices about the object origin, or None."""
    vs = geom.get("vertices")
    if not isinstance(vs, list) or not vs:
        return None
    scale = geom.get("scale", 1.0)
    sc = list(scale) if isinstance(scale, list | tuple) else [scale] * 3
    flat = vs if is_number(vs[0]) else [x for row in vs for x in row]
    if len(flat) % 3 or not all(is_number(x) for x in flat) or not all(is_number(s) for s in sc):
        return None
    return [max(abs(x) for x in flat[i::3]) * abs(sc[i]) for i in range(3)]


def _geometry(o: _Out, p: str, geom: Any, fixed: bool) -> None:
    if not isinstance(geom, dict):
        o.add(f"{p}.geometry = {short(geom)}: expected a geometry record")
        return
    kind = geom.get("type")
    if kind not in GEOMETRY_TYPES:
        o.add(
            f"{p}.geometry.type = {short(kind)}: not a geometry the world builder makes; "
            f"valid choices: {', '.join(GEOMETRY_TYPES)}"
        )
        return
    g = f"{p}.geometry"
    if kind == "box":
        o.vector(f"{g}.size", geom.get("size"), 3, MIN_SIZE_M, MAX_SIZE_M)
    elif kind in ("cylinder", "sphere"):
        o.number(f"{g}.radius", geom.get("radius"), MIN_SIZE_M, MAX_SIZE_M)
        if kind == "cylinder":
            o.number(f"{g}.height", geom.get("height"), MIN_SIZE_M, MAX_SIZE_M)
    elif kind == "cloth":
        if fixed:
            o.add(f"{p}.fixed: a cloth cannot be fixed")
        o.vector(f"{g}.size", geom.get("size"), 2, MIN_SIZE_M, MAX_SIZE_M)
        o.number(f"{g}.thickness", geom.get("thickness", 0.002), *CLOTH_THICKNESS_M)
        o.number(f"{g}.spacing", geom.get("spacing", 0.02), *CLOTH_SPACING_M)
    else:
        _mesh(o, g, geom)


def _mesh(o: _Out, g: str, geom: dict[str, Any]) -> None:
    scale = geom.get("scale", 1.0)
    ok = (
        o.vector(f"{g}.scale", scale, 3, MIN_MESH_SCALE, MAX_MESH_SCALE, "")
        if isinstance(scale, list | tuple)
        else o.number(f"{g}.scale", scale, MIN_MESH_SCALE, MAX_MESH_SCALE, "")
    )
    vs = geom.get("vertices")
    if vs is None:
        o.add(
            f"{g}: a mesh without its vertices names a file ({short(geom.get('path'))}); a "
            "plan carries its meshes (recompile it) and the runtime opens no file a plan names"
        )
        return
    if not isinstance(vs, list) or not 4 <= len(vs) <= 3 * MAX_MESH_VERTICES:
        o.add(f"{g}.vertices: expected a list of 4 to {MAX_MESH_VERTICES} vertices")
        return
    half = mesh_half_extent(geom)
    if half is None:
        o.add(f"{g}.vertices: expected [x, y, z] vertices of finite numbers")
        return
    if ok and not max(half) * 2 <= MAX_SIZE_M:
        o.add(
            f"{g}: the scaled mesh spans {2 * max(half):.6g} m, more than the "
            f"{MAX_SIZE_M:g} m a part may"
        )


def _affordances(o: _Out, p: str, obj: Any, kind: Any) -> None:
    for j, a in enumerate(obj.affordances):
        ap = f"{p}.affordances[{j}] ({short(a.id)})"
        extra = a.model_extra or {}
        for key, (lo, hi) in _AFF_DIMS.items():
            if extra.get(key) is not None:
                o.number(f"{ap}.{key}", extra[key], lo, hi, " N/m" if key == "stiffness" else " m")
        if a.type in CAVITY_TYPES:
            if kind != "box":
                o.add(f"{ap}: a {a.type} is cut into a box; the object is a {short(kind)}")
            for key in _CAVITY_NEEDS[a.type]:
                if extra.get(key) is None:
                    o.add(f"{ap}.{key}: a {a.type} needs it")
        if a.type == "button" and extra.get("travel") is not None:
            for key in ("stiffness", "diameter"):
                if extra.get(key) is None:
                    o.add(f"{ap}.{key}: a spring-loaded button needs it")
        _pose(o, f"{ap}.pose", a.pose)


def _pose(o: _Out, path: str, pose: Any) -> None:
    n = math.sqrt(sum(x * x for x in pose.quat_wxyz))
    if abs(n - 1.0) > 1e-6:
        o.add(f"{path}.quat_wxyz: not a unit quaternion (norm {n:.6g})")
    for i, x in enumerate(pose.pos):
        if abs(x) > MAX_POSITION_M:
            o.add(f"{path}.pos[{i}] = {x:.6g} m is outside +-{MAX_POSITION_M:g} m")


def scene_problems(plan: Plan) -> list[str]:
    """Every field of the plan's scene the world builder cannot build from the plan alone."""
    o = _Out()
    for i, obj in enumerate(plan.scene.objects):
        p = f"scene.objects[{i}] ({short(obj.id)})"
        extra = obj.model_extra or {}
        geom = extra.get("geometry")
        _geometry(o, p, geom, obj.fixed)
        if "mass" in extra:
            o.number(f"{p}.mass", extra["mass"], MIN_MASS_KG, MAX_MASS_KG, " kg")
        _pose(o, f"{p}.pose", obj.pose)
        kind = geom.get("type") if isinstance(geom, dict) else None
        _affordances(o, p, obj, kind)
        for j, g in enumerate(obj.grasps):
            _pose(o, f"{p}.grasps[{j}].pose", g.pose)
    return o.problems
