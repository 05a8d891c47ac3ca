"""What the compile-time feasibility checks cost: in-process compile of each example with
them and, as the baseline in the same run, with them switched off. Medians. Run:

    .venv/bin/python benchmarks/bench_feasibility.py
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import costream_compiler.feasibility as feasibility
from costream_compiler.compiler import compile_task

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
CASES = ("drill_insertion", "gpu_insertion", "press_button", "templated_peg_insertion")
REPEATS = 7


def _median_s(task: Path) -> float:
    runs = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        compile_task(task)
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def main() -> None:
    real_scene, real_stage = feasibility.scene_diagnostics, feasibility.stage_diagnostics
    results = {}
    for name in CASES:
        task = EXAMPLES / name / "task.yaml"
        compile_task(task)  # warm imports and caches
        feasibility.scene_diagnostics = lambda *a, **k: []
        feasibility.stage_diagnostics = lambda *a, **k: []
        off = _median_s(task)
        feasibility.scene_diagnostics, feasibility.stage_diagnostics = real_scene, real_stage
        on = _median_s(task)
        results[name] = (on, off)
        print(f"{name:26s} compile {on * 1000:7.1f} ms, without feasibility {off * 1000:7.1f} ms")
    extra = statistics.median(on - off for on, off in results.values())
    print(
        f"RESULT feasibility_extra_ms_median={extra * 1000:.1f} "
        + " ".join(f"{n}_ms={on * 1000:.1f}" for n, (on, _) in results.items())
    )


if __name__ == "__main__":
    main()
