"""Semantic behavior: ground a stage's task-frame anchor ``T_W_I`` over SE(3).

Quick start::

    from costream_plan.grounding import PointAlign, AxisAlign, solve
    terms = [PointAlign(p_I, p_W) for p_I, p_W in zip(keypoints_I, keypoints_W)]
    terms.append(AxisAlign((0, 0, 1), bore_axis_W, weight=2.0))
    result = solve(terms)            # cold: closed form / multi-start + local solve
    result = solve(terms, warm_start=result.T_W_I)   # re-observation: one local solve
    T_W_I = result.T_W_I
"""

from costream_plan.grounding.residuals import (
    LENGTH_SCALE_M,
    AxisAlign,
    FrameAlign,
    FreeAxis,
    OrientationAlign,
    PointAlign,
    PointOnPlane,
    Residual,
    ResidualKind,
    Standoff,
    term_value,
)
from costream_plan.grounding.solver import (
    GroundingError,
    GroundingMethod,
    GroundingResult,
    TermReport,
    solve,
)

__all__ = [
    "LENGTH_SCALE_M",
    "AxisAlign",
    "FrameAlign",
    "FreeAxis",
    "GroundingError",
    "GroundingMethod",
    "GroundingResult",
    "OrientationAlign",
    "PointAlign",
    "PointOnPlane",
    "Residual",
    "ResidualKind",
    "Standoff",
    "TermReport",
    "solve",
    "term_value",
]
