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


def register_robot_check(app: Any) -> None:
    """Add ``costream robot-check HOST`` to the typer ``app`` (costream_compiler/cli.py)."""
    import typer

    @app.command(name="robot-check")
    def robot_check_cmd(
        host: str = typer.Argument(..., help="the robot's address, e.g. 172.16.0.2"),
        duration: float = typer.Option(30.0, min=0.5, help="seconds to watch, s"),
        realtime: str = typer.Option("ignore", help="enforce | ignore (no motion runs)"),
        gripper: bool = typer.Option(True, help="read the Franka Hand's width too"),
    ) -> None:
        """First connection: print the wrench estimate (push the hand, check its sign), the
        hand's width and the state period. Never moves the arm."""
        if realtime not in ("enforce", "ignore"):
            typer.echo(f"error: --realtime: unknown {realtime!r}; valid choices: enforce, ignore")
            raise typer.Exit(2)
        if not host.strip():
            typer.echo("error: empty host; give the robot's address, e.g. 172.16.0.2", err=True)
            raise typer.Exit(2)
        try:
            import pylibfranka  # noqa: F401
        except ImportError:
            typer.echo("error: robot-check needs pylibfranka: pip install 'costream[franka]'")
            raise typer.Exit(2) from None
        from costream_runtime.franka.check import robot_check

        try:
            robot_check(host, duration, realtime, gripper, echo=typer.echo)
        except KeyboardInterrupt:
            typer.echo("stopped (the arm was not moved)")
        except Exception as e:  # no robot there
            typer.echo(f"error: the robot refused: {type(e).__name__}: {e}", err=True)
            raise typer.Exit(1) from None
