"""Whole-process start-up and compile times of the CLI (issues: compiler core, #33).

Runs ``costream --help`` and ``costream compile examples/gpu_insertion/task.yaml`` as fresh
processes, N times each, and prints medians. Targets (issue #33) on an idle machine:
--help <= 0.2 s, compile <= 0.3 s; the load average is printed beside them, since on a
shared host every figure scales with it. Also checks that compiling never imports mujoco.

    python benchmarks/bench_cli.py [--runs 15]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
COSTREAM = [sys.executable, "-m", "costream_compiler.cli"]


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=REPO)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=15)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "plan.json")
        task = str(REPO / "examples" / "gpu_insertion" / "task.yaml")
        help_cmd = [*COSTREAM, "--help"]
        compile_cmd = [*COSTREAM, "compile", task, "-o", out]
        load0 = os.getloadavg()[0]
        timed(help_cmd)  # warm the file cache once
        helps = [timed(help_cmd) for _ in range(args.runs)]
        compiles = [timed(compile_cmd) for _ in range(args.runs)]
        probe = subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; from costream_compiler.compiler import compile_task; "
                f"compile_task({task!r}); print('mujoco' in sys.modules)",
            ],
            capture_output=True,
            text=True,
            check=True,
            cwd=REPO,
        )
    mujoco_imported = probe.stdout.strip() == "True"
    load1 = os.getloadavg()[0]
    h, c = statistics.median(helps), statistics.median(compiles)
    print(
        f"costream --help           median {h * 1000:7.1f} ms  (min {min(helps) * 1000:.1f}, "
        f"max {max(helps) * 1000:.1f}; target <= 200 ms idle)"
    )
    print(
        f"costream compile (GPU)    median {c * 1000:7.1f} ms  (min {min(compiles) * 1000:.1f}, "
        f"max {max(compiles) * 1000:.1f}; target <= 300 ms idle)"
    )
    print(f"compiler imports mujoco: {mujoco_imported}")
    print(f"load average (1 min) {load0:.2f} before, {load1:.2f} after, {os.cpu_count()} CPUs")
    print(
        f"RESULT help_ms_median={h * 1000:.1f} compile_ms_median={c * 1000:.1f} "
        f"runs={args.runs} compile_imports_mujoco={int(mujoco_imported)} "
        f"load1={load0:.2f},{load1:.2f}"
    )


if __name__ == "__main__":
    main()
