"""CPU placement in the simulated world, judged on the true package: seated to the
socket's depth, flat within the socket's own 1 deg, still seated after the hand has left,
set down gently; and the judge catches a package set on the socket's rim (the socket 1.5 mm
from where the plan believes it: more than its 0.3 mm play and 0.8 mm lead-in)."""

from __future__ import annotations

import pytest

from costream_compiler.compiler import compile_task
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def plan():  # type: ignore[no-untyped-def]
    return compile_task(EXAMPLES / "cpu_placement" / "task.yaml")


def _check(s: dict) -> dict:
    return next(c for c in s["world"]["checks"] if c.get("stage") == "place_flat")


def test_the_cpu_is_seated_flat_in_its_socket(plan) -> None:  # type: ignore[no-untyped-def]
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    assert s["task_success"], s["world"]["reasons"]
    c = _check(s)
    assert c["in_place"]["depth_m"] == pytest.approx(0.0012, abs=0.0001)
    after = c["after_release"]
    assert after["ok"] and after["let_go"] and after["tilt_deg"] < 1.0
    assert abs(after["fell_m"]) < 0.0002  # set down, not dropped
    assert s["world"]["true_peak_force_n"] < 10.0  # the delicate-placement limit


def test_a_cpu_set_on_the_sockets_rim_fails(plan) -> None:  # type: ignore[no-untyped-def]
    opts = RunOptions(seed=0, displace="motherboard:0.0015,0,0", verbose=False)
    s = run_plan_sim(plan, opts, echo=lambda _m: None)
    assert not s["task_success"]
    c = _check(s)
    assert c["in_place"]["depth_m"] < 0.0004  # on the rim, not in the pocket
    assert any("depth" in r for r in s["world"]["reasons"])
    assert c["after_release"]["tilt_deg"] > 1.0  # and it tips once let go
