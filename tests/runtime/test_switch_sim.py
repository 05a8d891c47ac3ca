"""A push-on / push-off switch (a button with ``switch_at``) judged on the simulated cap:
the lamp example switches it once (on); a press that misses the cap leaves it off; two
presses switch it off again. Real compiler, solver and simulator."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from costream_compiler.compiler import compile_task
from costream_runtime.run import RunOptions, run_plan_sim
from tests.compiler.test_cli_bad_input import compile_expect_error
from tests.conftest import EXAMPLES

LAMP = EXAMPLES / "lamp_switch" / "task.yaml"


def _yaml12(d):  # type: ignore[no-untyped-def]
    """PyYAML reads the key ``on`` (a recovery rule's) as YAML 1.1's True: put it back."""
    if isinstance(d, dict):
        return {("on" if k is True else k): _yaml12(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_yaml12(v) for v in d]
    return d


def _press_check(s: dict) -> dict:
    return next(c for c in s["world"]["checks"] if c.get("stage", "").startswith("press"))


@pytest.mark.slow
def test_the_lamp_is_switched_on_once() -> None:
    s = run_plan_sim(compile_task(LAMP), RunOptions(seed=0, verbose=False), lambda _m: None)
    assert s["task_success"], s["world"]["reasons"]
    c = _press_check(s)
    assert c["switched"] == 1 and c["on"] and c["final_travel_m"] < 0.001


@pytest.mark.slow
def test_a_press_beside_the_switch_leaves_the_lamp_off() -> None:
    opts = RunOptions(seed=0, displace="lamp:0.03,0,0", verbose=False)
    s = run_plan_sim(compile_task(LAMP), opts, lambda _m: None)
    assert not s["task_success"]
    assert _press_check(s)["switched"] == 0
    assert "press: switch switched 0 times (off)" in s["world"]["reasons"]


@pytest.mark.slow
def test_two_presses_switch_the_lamp_off_again(tmp_path: Path) -> None:
    """The press_button example's stages, twice, on a button that is a switch."""
    task = _yaml12(yaml.safe_load((EXAMPLES / "press_button" / "task.yaml").read_text()))
    task["scene"]["objects"][0]["affordances"][0]["switch_at"] = 0.003
    again = [dict(st, name=st["name"] + "_again") for st in task["stages"]]
    task["stages"] += again
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(task, sort_keys=False))
    s = run_plan_sim(compile_task(path), RunOptions(seed=0, verbose=False), lambda _m: None)
    assert [c["switched"] for c in s["world"]["checks"] if "switched" in c] == [2, 2]
    assert not s["task_success"]
    assert any("switched 2 times (off)" in r for r in s["world"]["reasons"])


@pytest.mark.parametrize(
    ("button", "fragment"),
    [
        ("{id: b, type: button, diameter: 0.03, switch_at: 0.003}", "switch of a spring-loaded"),
        (
            "{id: b, type: button, diameter: 0.03, travel: 0.005, stiffness: 800, "
            "switch_at: 0.005}",
            "must be less than the button's travel",
        ),
    ],
)
def test_a_switch_needs_a_spring_button_and_a_reachable_point(
    tmp_path: Path, button: str, fragment: str
) -> None:
    text = LAMP.read_text()
    start = text.index("        - {id: switch")
    end = text.index("switch_at: 0.004}") + len("switch_at: 0.004}")
    (tmp_path / "task.yaml").write_text(text[:start] + "        - " + button + text[end:])
    out = compile_expect_error(tmp_path / "task.yaml", fragment, "switch_at")
    assert "task.yaml:" in out
