"""More convex solids for the simulated GelSight, and unions of them (any MuJoCo geom).

:mod:`costream_runtime.tactile.gelsight_sim` ray-casts a :class:`~.gelsight_sim.Shape`
along the sensor's ``+z``; it ships the cylinder and the box. This module adds the
sphere, the capsule and the convex mesh (MuJoCo collides with a mesh's convex hull, so
the hull is what presses into the gel), and :class:`CompoundShape`, the union of parts
placed in the object frame — the held object as the simulator has it, whatever geoms
make it up (:func:`shape_from_mujoco`).

Every shape implements the two methods the renderer needs:

* ``support_m(T_sensor_obj, dirs, xy_box_m)``: the support function ``max g · q`` of the
  solid (an upper bound is allowed; the union's is the max of its parts', i.e. that of
  the convex hull, which keeps the renderer's footprint bound conservative);
* ``height_field(T_sensor_obj, x_m, y_m, z_max_m)``: the lowest surface ``z`` on each
  vertical line (``1e9`` when the line misses); a union's is the minimum of its parts'.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.tactile.gelsight_sim import (
    _BIG,
    BoxShape,
    CylinderShape,
    Shape,
    Texture,
    _ray_coords,
    _ray_dir,
    _require_positive,
)

__all__ = [
    "CapsuleShape",
    "CompoundShape",
    "ConvexMeshShape",
    "SphereShape",
    "shape_from_mujoco",
]

_PLANE_MERGE_TOL = 1e-9  # hull facets whose plane equations agree to this are one face


@dataclass(frozen=True)
class SphereShape:
    """Solid sphere of ``radius_m`` centred at the object-frame origin (no texture)."""

    radius_m: float

    def __post_init__(self) -> None:
        _require_positive(radius_m=self.radius_m)

    def support_m(self, T_sensor_obj: SE3, dirs: np.ndarray, xy_box_m=None) -> np.ndarray:
        """``g · c + r |g|``."""
        return dirs @ T_sensor_obj.translation + self.radius_m * np.linalg.norm(dirs, axis=1)

    def height_field(self, T_sensor_obj: SE3, x_m, y_m, z_max_m: float = np.inf) -> np.ndarray:
        c = T_sensor_obj.translation
        rho2 = np.square(np.asarray(x_m) - c[0]) + np.square(np.asarray(y_m) - c[1])
        half2 = self.radius_m * self.radius_m - rho2
        hit = half2 >= 0.0
        return np.where(hit, c[2] - np.sqrt(np.maximum(half2, 0.0)), _BIG)


@dataclass(frozen=True)
class CompoundShape:
    """Union of solids ``parts = ((T_obj_part, shape), ...)`` in the object frame."""

    parts: tuple[tuple[SE3, Any], ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("CompoundShape needs at least one part")

    def support_m(self, T_sensor_obj: SE3, dirs: np.ndarray, xy_box_m=None) -> np.ndarray:
        """The max of the parts' support functions (that of their convex hull)."""
        return np.max(
            [s.support_m(T_sensor_obj @ T, dirs, xy_box_m) for T, s in self.parts], axis=0
        )

    def height_field(self, T_sensor_obj: SE3, x_m, y_m, z_max_m: float = np.inf) -> np.ndarray:
        h = None
        for T, s in self.parts:
            hp = s.height_field(T_sensor_obj @ T, x_m, y_m, z_max_m)
            h = hp if h is None else np.minimum(h, hp, out=h)
        return h


def CapsuleShape(radius_m: float, half_length_m: float, texture: Texture | None = None):
    """Capsule along the object's ``z`` (segment ``±half_length_m``, ``radius_m``).

    The union of its cylinder and the two end spheres; the texture, if any, is on the
    cylindrical part (``u = r θ``, ``v = z``).
    """
    _require_positive(radius_m=radius_m, half_length_m=half_length_m)
    ball = SphereShape(radius_m)
    return CompoundShape(
        (
            (SE3.identity(), CylinderShape(radius_m, 2.0 * half_length_m, texture)),
            (SE3.from_translation([0.0, 0.0, half_length_m]), ball),
            (SE3.from_translation([0.0, 0.0, -half_length_m]), ball),
        )
    )


@dataclass(frozen=True)
class ConvexMeshShape:
    """Convex polytope: the hull of ``vertices_m`` (object frame, ``(n, 3)``).

    The hull is stored as its face planes ``n_i · p <= b_i`` (coplanar triangles merged);
    a vertical ray enters at the largest entry parameter over the faces it approaches
    and leaves at the smallest exit (slab method). Texture is not supported on meshes.
    """

    vertices_m: np.ndarray
    _planes: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from scipy.spatial import ConvexHull  # only meshes need it

        v = np.asarray(self.vertices_m, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.isfinite(v).all():
            raise ValueError(f"ConvexMeshShape needs (n >= 4, 3) finite vertices, got {v.shape}")
        hull = ConvexHull(v)
        eq = hull.equations  # (F, 4): n · p + e <= 0, unit n
        key = np.round(eq / _PLANE_MERGE_TOL) * _PLANE_MERGE_TOL
        _, first = np.unique(key, axis=0, return_index=True)
        planes = eq[np.sort(first)].copy()
        planes[:, 3] *= -1.0  # n · p <= b
        object.__setattr__(self, "vertices_m", v[hull.vertices])
        object.__setattr__(self, "_planes", planes)

    @property
    def n_faces(self) -> int:
        """Distinct face planes of the hull."""
        return int(self._planes.shape[0])

    def support_m(self, T_sensor_obj: SE3, dirs: np.ndarray, xy_box_m=None) -> np.ndarray:
        """``max_v g · (R v + t)`` over the hull's vertices (exact)."""
        pts = self.vertices_m @ T_sensor_obj.rotation.T + T_sensor_obj.translation
        return (dirs @ pts.T).max(axis=1)

    def height_field(self, T_sensor_obj: SE3, x_m, y_m, z_max_m: float = np.inf) -> np.ndarray:
        d = np.asarray(_ray_dir(T_sensor_obj))
        n, b = self._planes[:, :3], self._planes[:, 3]
        nd = n @ d
        shape = np.broadcast_shapes(np.shape(x_m), np.shape(y_m))
        s_in = np.full(shape, -np.inf)
        s_out = np.full(shape, np.inf)
        # n · (o + s d) <= b  ⇔  s (n · d) <= b - n · o; n · o is affine in (x, y).
        for k, no in enumerate(_ray_coords(T_sensor_obj, x_m, y_m, n)):
            if abs(nd[k]) < 1e-12:  # parallel face: inside its slab or never
                outside = no > b[k]
                s_in[np.broadcast_to(outside, shape)] = np.inf
                continue
            s = np.subtract(b[k], no)
            s /= nd[k]
            if nd[k] < 0.0:
                np.maximum(s_in, s, out=s_in)
            else:
                np.minimum(s_out, s, out=s_out)
        return np.where(s_in <= s_out, s_in, _BIG)


# ---- from a MuJoCo model ------------------------------------------------------------------
def shape_from_mujoco(model: Any, geom_ids, texture: Texture | None = None) -> Shape:
    """The union of a body's geoms, in the body frame, as the renderer's shape.

    Uses ``model.geom_type``, ``geom_size``, ``geom_pos``/``geom_quat`` (pose in the body
    frame) and, for meshes, ``mesh_vertadr``/``mesh_vertnum``/``mesh_vert`` (vertices in
    the mesh frame, which ``geom_pos``/``geom_quat`` place). ``texture`` is applied to every
    box, cylinder and capsule part.

    Raises:
        ValueError: for a geom type the renderer cannot draw (plane, ellipsoid, height
            field, SDF), or a texture on a sphere or mesh part (named, with the choices).
    """
    import mujoco  # the runtime's simulator; imported here so the module loads without it

    G = mujoco.mjtGeom
    parts = []
    for g in geom_ids:
        kind = int(model.geom_type[g])
        size = np.asarray(model.geom_size[g], dtype=float)
        T = SE3.from_pos_quat(model.geom_pos[g], model.geom_quat[g])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}"
        if kind == G.mjGEOM_BOX:
            shape = BoxShape(tuple(2.0 * size), texture=texture)
        elif kind == G.mjGEOM_CYLINDER:
            shape = CylinderShape(size[0], 2.0 * size[1], texture=texture)
        elif kind == G.mjGEOM_CAPSULE:
            shape = CapsuleShape(size[0], size[1], texture=texture)
        elif kind in (G.mjGEOM_SPHERE, G.mjGEOM_MESH):
            if texture is not None:
                raise ValueError(
                    f"{name}: a surface relief can be drawn on box, cylinder and capsule "
                    "geoms; declare `surface: {relief: smooth}` for a sphere or mesh part"
                )
            if kind == G.mjGEOM_SPHERE:
                shape = SphereShape(size[0])
            else:
                m = int(model.geom_dataid[g])
                a, n = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
                shape = ConvexMeshShape(np.array(model.mesh_vert[a : a + n], dtype=float))
        else:
            raise ValueError(
                f"{name}: geom type {G(kind).name} has no tactile model; supported: "
                "box, cylinder, capsule, sphere, mesh"
            )
        parts.append((T, shape))
    if not parts:
        raise ValueError("shape_from_mujoco: the object has no geoms")
    if len(parts) == 1 and parts[0][0].distance(SE3.identity()) == (0.0, 0.0):
        return parts[0][1]
    return CompoundShape(tuple(parts))
