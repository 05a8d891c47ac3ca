"""Turn symmetry of a cavity about its axis, shared by the compiler, the solver, the judge
and the world draw.

A round bore maps onto itself under any turn about its axis; a square slot under quarter
turns; a rectangular slot under half turns. A grounding term that leaves the turn about an
axis free (``orientation_align`` with ``free_axis: z``, as written for round parts) must
still land on one of the target's symmetric turns when the target is not round: the
compiler stores the target's symmetry in the term (``turn_symmetry_deg``) and the solver
turns its answer about that axis onto the nearest one (:func:`snap_turn`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_PLANE = {0: (1, 2), 1: (2, 0), 2: (0, 1)}


def _key_boxes(target: dict[str, Any]) -> list[tuple[float, float, float, float]]:
    """A socket's key tabs as (centre x, centre y, half x, half y) in its frame, m."""
    sx, sy = float(target["width"]) / 2, float(target["length"]) / 2
    out = []
    for k in target.get("keys") or []:
        side, off = str(k["side"]), float(k.get("offset") or 0.0)
        w, p = float(k["width"]) / 2, float(k["protrusion"]) / 2
        sign = 1.0 if side[0] == "+" else -1.0
        if side[1] == "x":
            out.append((sign * (sx - p), off, p, w))
        else:
            out.append((off, sign * (sy - p), w, p))
    return out


def _keys_map(keys: list[tuple[float, float, float, float]], quarter_turns: int) -> bool:
    """Do the key tabs map onto themselves under ``quarter_turns`` turns of 90 deg?"""

    def turn(k: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        x, y, hx, hy = k
        for _ in range(quarter_turns % 4):
            x, y, hx, hy = -y, x, hy, hx
        return x, y, hx, hy

    def same(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
        return all(abs(u - v) < 1e-6 for u, v in zip(a, b, strict=True))

    return all(any(same(turn(k), j) for j in keys) for k in keys)


def yaw_symmetry_deg(target: dict[str, Any] | None) -> float | None:
    """The turn about its axis that maps a target cavity onto itself: None for a round
    bore (any turn), 90 for a square slot, 180 for a rectangular one, 360 otherwise; a
    socket's orientation keys (``keys``) count: a square socket keyed on one wall takes
    its part back only at a full turn."""
    if target is None or target.get("diameter") is not None:
        return None
    w, length = target.get("width"), target.get("length")
    if w is not None and length is not None:
        keys = _key_boxes(target)
        if math.isclose(float(w), float(length), rel_tol=1e-6) and _keys_map(keys, 1):
            return 90.0
        return 180.0 if _keys_map(keys, 2) else 360.0
    return 360.0


def turn_deg(R_ref: np.ndarray, R: np.ndarray, axis: int = 2) -> float:
    """The turn of ``R`` relative to ``R_ref`` about axis ``axis`` (0, 1, 2; any tilt of
    that axis removed), degrees."""
    D = np.asarray(R_ref).T @ np.asarray(R)
    i, j = _PLANE[axis]
    return math.degrees(math.atan2(D[j, i] - D[i, j], D[i, i] + D[j, j]))


def snap_turn(
    R_ref: np.ndarray, R: np.ndarray, symmetry_deg: float, axis: int = 2
) -> tuple[np.ndarray, float]:
    """``R`` turned about its own axis ``axis`` by the least angle that makes its turn
    relative to ``R_ref`` a multiple of ``symmetry_deg``; returns it and the angle, deg."""
    a = turn_deg(R_ref, R, axis)
    delta = round(a / symmetry_deg) * symmetry_deg - a
    c, s = math.cos(math.radians(delta)), math.sin(math.radians(delta))
    i, j = _PLANE[axis]
    Rk = np.eye(3)
    Rk[i, i], Rk[i, j], Rk[j, i], Rk[j, j] = c, -s, s, c
    return np.asarray(R) @ Rk, delta
