"""Surface relief from the Scene Summary: what the simulated GelSight draws on an object.

An object's ``surface`` (schema ``costream_compiler.schema.scene.SurfaceRelief``; absent
means smooth) maps to a :class:`~costream_runtime.tactile.gelsight_sim.Texture`:

=========  ==========================================================================
``relief``  texture
=========  ==========================================================================
smooth     none
flutes     :class:`HelicalFlutes` (``period_mm`` = lead, ``starts``, ``runout_z_mm``)
knurl      :class:`Knurl` (``period_mm`` = pitch, ``angle_deg``)
grain      :class:`Grain` (``period_mm`` = mean period, ``seed``)
=========  ==========================================================================

The renderer draws exactly what is declared: nothing is inferred from an object's class,
shape or name.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from costream_runtime.tactile.gelsight_sim import (
    HelicalFlutes,
    Knurl,
    Texture,
    _groove,
    _require_positive,
)

__all__ = ["RELIEF_KINDS", "Grain", "texture_from_surface"]

#: The ``surface.relief`` values the renderer draws.
RELIEF_KINDS: tuple[str, ...] = ("smooth", "flutes", "knurl", "grain")

_GRAIN_FAMILIES = 5  # groove families of a grain relief


@dataclass(frozen=True)
class Grain:
    """Irregular relief: the deepest of several raised-cosine groove families.

    Family ``k`` runs at an angle spread over 180° (jittered by ``seed``) with a period
    ``period_m`` times a factor in ``[0.7, 1.4]``; no direction or shift leaves the whole
    pattern invariant, so it makes in-plane motion observable on a flat face.
    """

    period_m: float
    depth_m: float
    seed: int = 0
    width_frac: float = 0.4

    def __post_init__(self) -> None:
        _require_positive(period_m=self.period_m, depth_m=self.depth_m)

    @cached_property
    def _families(self) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        ang = (np.arange(_GRAIN_FAMILIES) + rng.uniform(-0.3, 0.3, _GRAIN_FAMILIES)) * (
            np.pi / _GRAIN_FAMILIES
        )
        k = 1.0 / (self.period_m * rng.uniform(0.7, 1.4, _GRAIN_FAMILIES))
        phase = rng.uniform(0.0, 1.0, _GRAIN_FAMILIES)
        return np.stack([k * np.cos(ang), k * np.sin(ang), phase], axis=1)

    def relief_m(self, u_m: np.ndarray, v_m: np.ndarray, circumference_m: float | None):
        out = None
        for ku, kv, ph in self._families:
            if circumference_m is not None:  # close the pattern around a cylinder
                ku = max(1.0, round(circumference_m * abs(ku))) / circumference_m * np.sign(ku)
            g = _groove(u_m * float(ku) + v_m * float(kv) + ph, self.width_frac, self.depth_m)
            out = g if out is None else np.maximum(out, g, out=out)
        return out


def texture_from_surface(surface: dict[str, Any] | None, where: str = "surface") -> Texture | None:
    """The texture of a plan object's ``surface`` entry (None for smooth or absent).

    Raises:
        ValueError: on an unknown relief or a missing parameter (naming ``where``).
    """
    if not surface:
        return None
    kind = surface.get("relief", "smooth")
    if kind not in RELIEF_KINDS:
        raise ValueError(f"{where}.relief: got {kind!r}, expected one of {list(RELIEF_KINDS)}")
    if kind == "smooth":
        return None
    try:
        depth_m = float(surface["amplitude_mm"]) * 1e-3
        period_m = float(surface["period_mm"]) * 1e-3
    except KeyError as e:
        raise ValueError(f"{where}: relief {kind!r} needs {e.args[0]}") from None
    if kind == "flutes":
        runout = surface.get("runout_z_mm")
        return HelicalFlutes(
            lead_m=period_m,
            depth_m=depth_m,
            n_starts=int(surface.get("starts") or 2),
            runout_z_m=None if runout is None else float(runout) * 1e-3,
        )
    if kind == "knurl":
        angle_deg = float(surface.get("angle_deg") or 30.0)
        return Knurl(pitch_m=period_m, depth_m=depth_m, angle_deg=angle_deg)
    return Grain(period_m=period_m, depth_m=depth_m, seed=int(surface.get("seed") or 0))
