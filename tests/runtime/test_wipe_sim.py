"""Wiping a whiteboard in the simulated world, judged on the true world: the share of the
marked rectangle the eraser's felt passed over while pressing inside the ink's force band.
The judge catches ink that needs more force than the wipe's force loop gives."""

from __future__ import annotations

import copy

import pytest

from costream_compiler.compiler import compile_task
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def plan():  # type: ignore[no-untyped-def]
    return compile_task(EXAMPLES / "whiteboard_wipe" / "task.yaml")


def _wipe(s: dict) -> dict:
    return next(c for c in s["world"]["checks"] if c.get("stage") == "wipe")


def test_the_wipe_erases_the_marking_pressing_inside_its_band(plan) -> None:  # type: ignore[no-untyped-def]
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    assert s["task_success"], s["world"]["reasons"]
    c = _wipe(s)
    assert c["erased_fraction"] >= 0.8
    assert c["contact_in_band_fraction"] > 0.95 and c["peak_normal_force_n"] <= 20.0


def test_ink_that_needs_more_force_than_the_wipe_gives_stays(plan) -> None:  # type: ignore[no-untyped-def]
    world = copy.deepcopy(plan.scene.model_dump(mode="json"))
    board = next(o for o in world["objects"] if o["id"] == "whiteboard")
    board["affordances"][0]["marking"]["force_band_n"] = [25.0, 40.0]  # over the 10 N target
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False, world=world), echo=lambda _m: None)
    assert not s["task_success"]
    c = _wipe(s)
    assert c["erased_fraction"] < 0.05 and c["contact_in_band_fraction"] < 0.05
    assert any("erased" in r for r in s["world"]["reasons"])
