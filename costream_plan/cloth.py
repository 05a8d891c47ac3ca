"""A cloth's simulated mesh, shared by the compiler (its vertex limit) and the world builder
(the MuJoCo flex grid), so the two count the same vertices."""

from __future__ import annotations

from collections.abc import Sequence


def grid_counts(size: Sequence[float], spacing: float) -> tuple[int, int]:
    """Vertices along x and y of a ``size`` [x, y] sheet meshed at about ``spacing`` pitch
    (rounded so the sheet's edges lie on the grid; at least two a side)."""
    nx, ny = (max(2, round(float(e) / float(spacing)) + 1) for e in size)
    return nx, ny
