"""``python -m costream_runtime``: run or verify a plan with the runtime alone.

The runtime needs only the plan contract (``costream_plan``) and itself, not the compiler:
a robot computer can execute plans compiled elsewhere. The checks are the runtime's own
(hash, structure, safety envelope, optional signature); the calibration-level check of
``costream verify`` needs the compiler's calibration files and is skipped here.

    python -m costream_runtime verify plan.json [--require-signature KEY.pub]
    python -m costream_runtime run plan.json --sim [--seed N] [--out DIR] [--quiet]
                                   [--require-signature KEY.pub] [--video [PATH]]
    python -m costream_runtime run plan.json --robot HOST [--inner-loop position|torque]
                                   [--realtime enforce|ignore] [--out DIR] [--quiet]
                                   [--tactile SOURCE --tactile-calibration FILE]

Exit codes as ``costream``: 0 ok, 1 the task failed, 2 invalid input (nothing moved).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m costream_runtime", description=__doc__.split("\n")[0]
    )
    sub = ap.add_subparsers(dest="command", required=True)
    for name in ("verify", "run"):
        p = sub.add_parser(name)
        p.add_argument("plan", type=Path)
        p.add_argument("--require-signature", type=Path, default=None, metavar="KEY.pub")
        if name == "run":
            p.add_argument("--sim", action="store_true", help="run in the MuJoCo simulation")
            p.add_argument("--seed", type=int, default=0)
            p.add_argument("--out", type=Path, default=None)
            p.add_argument("--quiet", action="store_true")
            p.add_argument("--video", nargs="?", const="", default=None, metavar="PATH",
                           help="an MP4 of the run (no PATH: video.mp4 in --out)")  # fmt: skip
            p.add_argument("--video-fps", type=float, default=25.0)
            p.add_argument("--robot", default=None, metavar="HOST", help="a Franka FR3")
            p.add_argument("--inner-loop", default=None, help="--robot: position or torque")
            p.add_argument("--realtime", default="enforce", help="--robot: enforce or ignore")
            p.add_argument("--tactile", default=None, metavar="SOURCE",
                           help="--robot: a GelSight device or recording")  # fmt: skip
            p.add_argument("--tactile-calibration", type=Path, default=None, metavar="FILE")
    args = ap.parse_args(argv)

    from costream_plan.errors import CostreamError
    from costream_runtime.trust import load_trusted_plan

    try:
        plan = load_trusted_plan(args.plan, public_key=args.require_signature)
    except CostreamError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_code
    if args.command == "verify":
        print(
            f"{args.plan}: ok (schema {plan.schema_version}, platform {plan.platform.id}, "
            f"{len(plan.stages)} stages inside the runtime envelope, sha256 "
            f"{plan.plan_sha256[:12]})"
        )
        return 0
    if args.sim and args.robot is not None:
        print("error: --sim and --robot exclude each other; pass one", file=sys.stderr)
        return 2
    if args.robot is None and (args.tactile is not None or args.tactile_calibration is not None):
        opt = "--tactile" if args.tactile is not None else "--tactile-calibration"
        print(f"error: {opt} is for --robot runs", file=sys.stderr)
        return 2
    if args.robot is not None:
        from costream_runtime.franka.cli import run_on_robot

        return run_on_robot(
            plan,
            args.robot,
            args.inner_loop,
            args.realtime,
            args.out,
            not args.quiet,
            None,
            print,
            tactile=args.tactile,
            tactile_calibration=args.tactile_calibration,
        )
    if not args.sim:
        print("error: pass --sim (MuJoCo) or --robot HOST (a Franka arm)", file=sys.stderr)
        return 2
    from costream_runtime.run import RunOptions, run_plan_sim
    from costream_runtime.video import prefer_headless_gl, video_path

    try:
        if args.video is not None:
            prefer_headless_gl()
        opts = RunOptions(
            seed=args.seed,
            out_dir=args.out,
            verbose=not args.quiet,
            video=None if args.video is None else video_path(args.video, args.out),
            video_fps=args.video_fps,
        )
        if opts.video is not None:
            from costream_runtime.video import check_video_options

            check_video_options(opts.video_options())
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    summary = run_plan_sim(plan, opts, echo=print)
    return 0 if summary["task_success"] else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
