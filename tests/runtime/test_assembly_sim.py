"""The CPU -> RAM -> GPU assembly in one simulated run, judged per subtask on the true
world (the CPU seated flat, the RAM latched, the GPU seated) and as a whole."""

from __future__ import annotations

import pytest

from costream_compiler.compiler import compile_task
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

pytestmark = pytest.mark.slow


def test_the_three_parts_are_assembled_in_one_run() -> None:
    plan = compile_task(EXAMPLES / "pc_assembly" / "task.yaml")
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    assert s["task_success"], s["world"]["reasons"]
    checks = {c["stage"]: c for c in s["world"]["checks"]}
    cpu = checks["cpu_place_flat"]["after_release"]
    assert cpu["ok"] and cpu["tilt_deg"] < 1.0
    ram = checks["ram_latch"]
    assert ram["latched"] and ram["latches_shut"] == 2 and ram["let_go"]
    gpu = checks["gpu_insert"]
    assert gpu["in_place"]["ok"] and gpu["after_release"]["ok"]
