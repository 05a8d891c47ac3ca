"""The drawn quantities of a family description: a constant, a uniform range, or weighted
bands, and weighted discrete choices; each knows its bounds (for the description's physical
checks) and draws itself from a numpy generator.

In YAML a quantity is written as a number (``0.0``), a uniform range ``[lo, hi]``, or bands
``{bands: [{value: 0.0, weight: 1}, {range: [0.0005, 0.002], weight: 2}]}`` (a band is drawn
with probability proportional to its weight, then its value or a uniform draw in its range).
A choice is a mapping of names to weights ``{cylinder: 1, plug: 0.5}``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, Discriminator, Field, Tag, model_validator

from costream_compiler.schema.common import Finite, StrictModel

Weight = Annotated[float, Field(gt=0.0, le=1e6, allow_inf_nan=False)]


def _ordered(r: list[float]) -> list[float]:
    if r[0] > r[1]:
        raise ValueError(f"range [{r[0]:g}, {r[1]:g}]: the minimum is above the maximum")
    return r


#: ``[lo, hi]``, drawn uniformly; ``lo == hi`` is a constant
Range = Annotated[list[Finite], Field(min_length=2, max_length=2), AfterValidator(_ordered)]


class Band(StrictModel):
    """One band of a banded quantity: a ``value`` or a ``range``, drawn with ``weight``."""

    value: Finite | None = None
    range: Range | None = None
    weight: Weight = 1.0

    @model_validator(mode="after")
    def _one(self) -> Band:
        if (self.value is None) == (self.range is None):
            raise ValueError("a band takes exactly one of 'value' or 'range'")
        return self

    def bounds(self) -> tuple[float, float]:
        if self.range is not None:
            return self.range[0], self.range[1]
        assert self.value is not None
        return self.value, self.value


class Bands(StrictModel):
    bands: Annotated[list[Band], Field(min_length=1, max_length=32)]


def _kind(v: Any) -> str:
    if isinstance(v, dict):
        return "bands"
    if isinstance(v, list):
        return "range"
    return "const"


Quantity = Annotated[
    Annotated[Finite, Tag("const")]
    | Annotated[Range, Tag("range")]
    | Annotated[Bands, Tag("bands")],
    Discriminator(_kind),
]


def bounds(q: float | list[float] | Bands) -> tuple[float, float]:
    """The smallest and largest value ``q`` can draw."""
    if isinstance(q, Bands):
        bs = [b.bounds() for b in q.bands]
        return min(b[0] for b in bs), max(b[1] for b in bs)
    if isinstance(q, list):
        return q[0], q[1]
    return float(q), float(q)


def draw(rng: np.random.Generator, q: float | list[float] | Bands) -> float:
    """One value of ``q``."""
    if isinstance(q, Bands):
        w = np.array([b.weight for b in q.bands])
        band = q.bands[int(rng.choice(len(w), p=w / w.sum()))]
        return draw(rng, band.range if band.range is not None else float(band.value or 0.0))
    if isinstance(q, list):
        return float(rng.uniform(q[0], q[1])) if q[1] > q[0] else float(q[0])
    return float(q)


def choice(rng: np.random.Generator, weights: dict[str, float]) -> str:
    """One name of a weighted choice (in the order written)."""
    names = list(weights)
    w = np.array([weights[n] for n in names])
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def choices_of(*names: str) -> Any:
    """A weighted choice among ``names``: a non-empty mapping name -> weight."""
    return Annotated[
        dict[Literal[names], Weight],  # type: ignore[valid-type]
        Field(min_length=1),
    ]
