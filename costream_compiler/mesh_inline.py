"""Meshes travel inside the plan: their vertices are read at compile time.

A plan names no file (it must run on another machine, from any folder), so a ``mesh``
geometry's file — OBJ or STL, relative to the task's folder, checked by
:mod:`costream_compiler.feasibility` — is read here and its vertices are written into the
plan's Scene Summary (``geometry.vertices``, metres before ``scale``, with the file's
``sha256``). The simulated world builds the convex hull of those vertices, exactly as
MuJoCo does from the file.
"""

from __future__ import annotations

import hashlib
import struct
from pathlib import Path

import numpy as np

#: At most this many distinct vertices are carried (a convex hull needs far fewer).
MAX_MESH_VERTICES = 20_000
#: Vertices are rounded to this (m) so the plan is the same on every machine.
VERTEX_DECIMALS = 9


def _obj_vertices(text: str) -> np.ndarray:
    rows = []
    for line in text.splitlines():
        if line.startswith("v "):
            parts = line.split()
            rows.append([float(v) for v in parts[1:4]])
    return np.asarray(rows, dtype=float).reshape(-1, 3)


def _stl_vertices(raw: bytes) -> np.ndarray:
    if len(raw) >= 84 and 84 + 50 * struct.unpack_from("<I", raw, 80)[0] == len(raw):
        # binary: 80-byte header, count, then per triangle a normal, 3 vertices, 2 bytes
        rec = np.frombuffer(
            raw, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", 9), ("a", "<u2")]), offset=84
        )
        return np.asarray(rec["v"], dtype=float).reshape(-1, 3)
    rows = []
    for line in raw.decode("utf-8", "replace").splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[0].lower() == "vertex":
            rows.append([float(v) for v in parts[1:4]])
    return np.asarray(rows, dtype=float).reshape(-1, 3)


def mesh_record(path: Path) -> dict[str, object]:
    """``{"vertices": [[x, y, z], ...], "sha256": ...}`` of a mesh file.

    Raises:
        ValueError: when the file has fewer than 4 finite vertices or more than
            :data:`MAX_MESH_VERTICES` distinct ones.
    """
    raw = Path(path).read_bytes()
    if path.suffix.lower() == ".stl":
        v = _stl_vertices(raw)
    else:
        v = _obj_vertices(raw.decode("utf-8", "replace"))
    v = v[np.all(np.isfinite(v), axis=1)]
    v = np.unique(np.round(v, VERTEX_DECIMALS), axis=0)
    if len(v) < 4:
        raise ValueError(f"the mesh has {len(v)} distinct vertices; a solid needs at least 4")
    if len(v) > MAX_MESH_VERTICES:
        raise ValueError(
            f"the mesh has {len(v)} distinct vertices; at most {MAX_MESH_VERTICES} are carried "
            "in a plan (simplify it: the simulator uses its convex hull)"
        )
    return {
        "vertices": v.tolist(),
        "sha256": hashlib.sha256(raw).hexdigest(),
    }
