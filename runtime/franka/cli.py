"""The ``costream run --robot`` entry point (kept here so that cli.py holds one hook)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def run_on_robot(
    plan: Any,
    host: str,
    inner_loop: str | None,
    realtime: str,
    out: Path | None,
    verbose: bool,
    tick: str | None,
    echo: Callable[[str], None],
    tactile: str | None = None,
    tactile_calibration: Path | None = None,
) -> int:
    """Exit code: 0 every stage done, 1 a stage stopped (or Ctrl-C), 2 bad input."""
    from costream_runtime.franka.run import (
        RobotOptions,
        RobotRunError,
        check_robot_options,
        run_plan_robot,
    )

    opts = RobotOptions(
        host=host,
        inner_loop=inner_loop,
        realtime=realtime,
        out_dir=out,
        verbose=verbose,
        tick=tick,
        tactile=tactile,
        tactile_calibration=tactile_calibration,
    )
    try:
        check_robot_options(plan, opts)
    except RobotRunError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        summary = run_plan_robot(plan, opts, echo=echo)
    except RobotRunError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # libfranka: no robot there, real-time refused, ...
        name = type(e).__name__
        hint = ""
        if name == "RealtimeException":
            hint = " (no real-time kernel: see README 'Running on a Franka', or --realtime ignore)"
        elif name == "NetworkException":
            hint = f" (is the robot at {host} reachable, FCI enabled in Desk, brakes open?)"
        print(f"error: the robot refused: {name}: {e}{hint}", file=sys.stderr)
        return 1
    return 0 if summary["task_success"] else 1
