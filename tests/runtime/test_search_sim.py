"""``search_retry`` in the simulated world: a card off along its slot finds the slot.

The motherboard lies 3 mm along the slot from where the plan believes it (beyond the
slot's 1.5 mm chamfer and 1 mm play), so the card's edge lands on the board and the
insertion stalls. The search steps the anchor by the capture range, -/+ along the slot,
and a later attempt seats the card — judged on the simulated card in the displaced slot.
"""

from __future__ import annotations

import numpy as np
import pytest

from costream_compiler.compiler import compile_task
from costream_plan.model import LateralSearch, SearchRetry
from costream_plan.se3 import SE3
from costream_runtime.executor import Executor
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES


def test_search_points_alternate_about_the_anchor_by_growing_steps() -> None:
    rule = SearchRetry(
        on="no_progress", action="search_retry", max_retries=4, back_off_m=0.01,
        search=LateralSearch(axis_I=(0.0, 1.0, 0.0), step_m=0.0025),
    )  # fmt: skip
    base = SE3.from_rpy_deg([0.1, 0.2, 0.3], [0.0, 0.0, 90.0])
    offs = []
    for k in range(1, 5):
        T, note = Executor._search_point(rule, k, base)
        d = base.inverse() @ T  # in the anchor's (task) frame
        assert np.allclose(d.rotation, np.eye(3)) and f"try {k}/4" in note
        offs.append(d.translation)
    assert np.allclose(offs, [[0, s, 0] for s in (0.0025, -0.0025, 0.005, -0.005)])


@pytest.mark.slow
def test_a_stalled_card_finds_a_slot_off_along_its_length() -> None:
    plan = compile_task(EXAMPLES / "gpu_insertion" / "task.yaml")
    lines: list[str] = []
    # the slot's length runs along the world's x here (board turned 90 deg)
    s = run_plan_sim(
        plan, RunOptions(seed=0, displace="motherboard:0.003,0,0", verbose=True),
        echo=lines.append,
    )  # fmt: skip
    assert s["task_success"], s["world"]
    check = next(c for c in s["world"]["checks"] if c.get("stage") == "insert")
    assert check["ok"] and check["in_place"]["lateral_m"] < 0.002
    searched = [m for m in lines if "search:" in m]
    assert searched and "try 1/4" in searched[0]  # it did stall at the believed slot first
    # the run's summary (and an evaluation trial's record) lists the recoveries made
    rec = [(r["stage"], r["guard"], r["action"]) for r in s["recoveries"]]
    assert ("insert", "no_progress", "search_retry") in rec
