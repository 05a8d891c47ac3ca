"""``depth_reached`` fires close to the planned depth where the part runs free in its
cavity, and within the seated tolerance where it meets the cavity's floor or spring seat
there (it cannot go on, and its estimated in-hand pose reads a few tenths short)."""

from __future__ import annotations

import pytest

from costream_compiler.compiler import compile_task
from costream_compiler.profiles import load_calibration
from tests.conftest import EXAMPLES


def _depth_guards(task: str) -> dict[str, float]:
    plan = compile_task(EXAMPLES / task / "task.yaml")
    return {
        st.name: g.tolerance_m
        for st in plan.stages
        for g in st.guards.success
        if g.type == "depth_reached"
    }


def test_free_running_and_seated_insertions_get_their_tolerances() -> None:
    tol = load_calibration("franka_panda").success_tolerance
    # a bit 20 mm into a 30 mm bore, a card 6 mm into an 8 mm slot: free running
    free = pytest.approx(tol["depth_free_running_m"])
    assert _depth_guards("drill_insertion") == {"insert": free}
    assert _depth_guards("gpu_insertion") == {"insert": free}
    # a DIMM 3.3 mm in, on the spring seat 3.5 mm in (5 mm slot, 1.5 mm latch travel)
    assert _depth_guards("ram_insertion") == {"seat": pytest.approx(tol["depth_m"])}
    assert tol["depth_free_running_m"] < tol["depth_m"]
