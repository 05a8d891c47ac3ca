"""One randomised trial: draw a true world, perceive it, compile from the perception, run the
plan against the truth, judge the truth.

Conditions:

- ``full``: the runtime as it is (tactile residual, force loop, guard-driven recovery,
  re-observation for ``reground``);
- ``ablate-reactive``: no tactile residual and no force loop (the paper's ablation, without
  injected perturbation);
- ``open-loop``: a baseline in the spirit of VoxPoser: one perceived snapshot (no
  re-observation), stiff position tracking (libfranka's default Cartesian impedance,
  3000 N/m / 300 Nm/rad, critically damped, on every axis), no tactile residual, no force
  loop, and every recovery rule replaced by a safe stop (no guard-driven recovery).

The world a seed draws does not depend on the condition, so conditions are compared on the
same worlds (paired trials).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from costream_plan.model import Plan

CONDITIONS: tuple[str, ...] = ("full", "ablate-reactive", "open-loop")
#: the open-loop baseline's stiff Cartesian impedance (libfranka's default behaviour)
STIFF_K: tuple[float, ...] = (3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0)


@functools.lru_cache(maxsize=16)
def _loaded(task: str) -> Any:
    from costream_compiler.loader import load_task

    return load_task(Path(task))


@functools.lru_cache(maxsize=16)
def _nominal(task: str) -> Plan:
    from costream_compiler.compiler import compile_loaded

    return compile_loaded(_loaded(task))


def task_name(task: str | Path) -> str:
    """A task's name in the table: its folder's name."""
    return Path(task).parent.name


def trial_rng(task: str | Path, seed: int) -> np.random.Generator:
    """The generator of a trial's world: seeded by the seed and the task (not the condition)."""
    return np.random.default_rng([int(seed), zlib.crc32(task_name(task).encode())])


def compile_perceived(task: str, perceived: dict[str, Any]) -> Plan:
    """Compile ``task`` from a Scene Summary whose object poses are what perception saw."""
    from costream_compiler.compiler import compile_loaded
    from costream_compiler.schema.common import Pose

    lt = _loaded(task)
    scene = lt.task.scene
    objects = []
    for o in scene.objects:
        T = perceived[o.id]
        pose = Pose(pos=T.translation.tolist(), quat_wxyz=T.quat_wxyz.tolist())
        objects.append(o.model_copy(update={"pose": pose}))
    task_model = lt.task.model_copy(update={"scene": scene.model_copy(update={"objects": objects})})
    return compile_loaded(dataclasses.replace(lt, task=task_model))


def open_loop_plan(plan: Plan) -> Plan:
    """The plan as the open-loop baseline runs it (stiff tracking, no residual, no force
    loop, no recovery), resealed; still inside the runtime's safety envelope."""
    from costream_plan.io import seal

    p = plan.model_dump(mode="json")
    K = np.asarray(STIFF_K)
    for st in p["stages"]:
        c = st["controller"]
        c["mode"] = "impedance"
        c["stiffness"] = K.tolist()
        c["damping"] = (2.0 * np.sqrt(K)).tolist()
        c["compliant_axes"] = [False] * 6
        c["force_target"] = [0.0] * 6
        st["composition"]["owned"] |= {"residual": [], "force": []}
        st["recovery"] = [{"on": r["on"], "action": "safe_stop"} for r in st["recovery"]]
    return seal(p)


def run_trial(
    task: str,
    condition: str,
    seed: int,
    profile: dict[str, Any],
    perturb: str | None = None,
    run_dir: Path | None = None,
) -> dict[str, Any]:
    """Run one trial and return its record (one line of trials.jsonl); with ``run_dir``,
    also its run folder (as ``costream run --out``) with its ``report.html``."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.evaluation.profile import judge_tolerances
    from costream_compiler.evaluation.world_draw import draw_world
    from costream_runtime.run import RunOptions, run_plan_sim
    from costream_runtime.sim.variation import draw_physics

    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; valid choices: {', '.join(CONDITIONS)}")
    wall0 = time.perf_counter()
    nominal = {"scene": _nominal(task).scene.model_dump(mode="json")}
    rng = trial_rng(task, seed)
    true_scene, perceived, offsets = draw_world(rng, nominal["scene"], profile)
    phys = draw_physics(rng, profile, nominal["scene"])
    rec: dict[str, Any] = {
        "task": task_name(task),
        "condition": condition,
        "seed": int(seed),
        "perturb": perturb,
        "world": offsets,
        "physics": phys,
    }
    try:
        plan = compile_perceived(task, perceived)
    except CostreamError as e:
        return rec | _failed("compile", f"compile from the perceived scene: {e}", wall0)
    if condition == "open-loop":
        plan = open_loop_plan(plan)
    opts = RunOptions(
        seed=int(seed),
        perturb=perturb,
        ablate=None if condition == "full" else "reactive",
        verbose=False,
        world=true_scene,
        variation=phys,
        reobserve=condition != "open-loop",
        judge=judge_tolerances(plan),
        out_dir=run_dir,
    )
    s = run_plan_sim(plan, opts, echo=lambda _m: None)
    if run_dir is not None:
        from costream_runtime.report_html import make_html_report

        make_html_report(run_dir)
    world = s["world"]
    return rec | {
        "success": bool(s["task_success"]),
        "sim_unstable": bool(s["sim_unstable"]),
        "failed_stage": s["failed_stage"],
        "failure_reason": s["failure_reason"],
        "true_peak_force_n": world["true_peak_force_n"],
        "estimated_peak_force_n": s["peak_force_n"],
        "stages_done": s["stages_done"],
        "stages_total": s["stages_total"],
        "perturbation_applied_deg": s["perturbation_applied_deg"],
        "perturbation_requested_deg": s["perturbation_requested_deg"],
        "perturbation_reached": s["perturbation_reached"],
        "duration_s": s["duration_s"],
        "recoveries": s["recoveries"],
        "wall_s": round(time.perf_counter() - wall0, 3),
        "judge": {"checks": world["checks"], "reasons": world["reasons"]},
    }


def _failed(stage: str, reason: str, wall0: float) -> dict[str, Any]:
    return {
        "success": False,
        "sim_unstable": False,
        "failed_stage": stage,
        "failure_reason": reason,
        "true_peak_force_n": 0.0,
        "estimated_peak_force_n": 0.0,
        "stages_done": 0,
        "stages_total": 0,
        "perturbation_applied_deg": 0.0,
        "duration_s": 0.0,
        "recoveries": [],
        "wall_s": round(time.perf_counter() - wall0, 3),
        "judge": {"checks": [], "reasons": [reason]},
    }


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))
