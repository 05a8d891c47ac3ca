"""Checks of ``costream run`` arguments against the plan, before the simulation starts.

A run takes seconds to minutes; an argument that cannot work (a ``--displace`` of an
object the plan does not have, a displacement of NaN or a kilometre, an ``--out`` that is
a file or in a read-only place) must fail at once with a clear message, not after the run
or with a traceback from inside it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from costream_plan.model import Plan

#: Largest ``--displace`` accepted, m: a what-if of a perception error or a bumped
#: fixture, not a teleport (a larger move puts parts inside the table or out of reach).
MAX_DISPLACE_M = 0.1
#: The files a run writes into its folder (costream_runtime.recorder).
RUN_FILES = ("log.npz", "events.json", "summary.json")


def check_run_arguments(plan: Plan, opts: Any) -> None:
    """Refuse run options that cannot apply to ``plan``.

    Args:
        plan: A verified plan.
        opts: The :class:`costream_runtime.run.RunOptions` of the run.

    Raises:
        ValueError: With a message naming the option, what is wrong and the valid choices.
    """
    from costream_plan.safe_io import SafeIOError, check_output_folder, check_output_path

    if opts.displacement is not None:
        obj_id, d = opts.displacement
        ids = [o.id for o in plan.scene.objects]
        if obj_id not in ids:
            raise ValueError(
                f"--displace: the plan has no object {obj_id!r}; valid choices: {', '.join(ids)}"
            )
        if not all(math.isfinite(v) for v in d):
            raise ValueError(f"--displace: {d} is not a finite displacement (metres)")
        norm = math.sqrt(sum(v * v for v in d))
        if norm > MAX_DISPLACE_M:
            raise ValueError(
                f"--displace: {norm:g} m is more than the {MAX_DISPLACE_M:g} m a what-if "
                "displacement may move an object"
            )
    if opts.out_dir is not None:
        try:
            check_output_folder(opts.out_dir, what="run folder (--out)", allow_link=False)
            for name in RUN_FILES:  # a link or folder in their place fails now, not after
                if os.path.lexists(Path(opts.out_dir) / name):
                    check_output_path(Path(opts.out_dir) / name, what=f"run folder's {name}")
        except SafeIOError as e:
            raise ValueError(f"--out: {e}") from None
    check_world(plan, opts)
    video = opts.video_options() if hasattr(opts, "video_options") else None
    if video is not None:
        from costream_runtime.video import check_video_options

        check_video_options(video)  # a VideoError is a ValueError


def check_world(plan: Plan, opts: Any) -> None:
    """Build the simulated world's objects (no robot: milliseconds) before the run starts,
    so a scene the world builder cannot make is the input's fault (exit 2), named, and not
    an error from inside the run. The trust check refuses such plans already
    (costream_runtime.scene_checks); this is the world builder's own word on it, with
    ``--displace`` applied.

    Raises:
        ValueError: The world cannot be built (the message names the object).
    """
    from costream_runtime.run import world_scene
    from costream_runtime.sim.world_builder import SceneError, build_spec

    try:
        build_spec(world_scene(plan, opts), include_robot=False).compile()
    except SceneError as e:
        raise ValueError(f"the plan's scene cannot be built: {e}") from None
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"the plan's scene cannot be built: {type(e).__name__}: {e}") from None
    except Exception as e:  # mujoco's compile error (mujoco.FatalError / ValueError)
        raise ValueError(f"the plan's scene cannot be built: {e}") from None
