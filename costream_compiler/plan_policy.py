"""What ``verify`` adds to the runtime's trust check when the compiler is at hand.

The runtime judges a plan by itself (:mod:`costream_runtime.trust`): its hash, structure,
safety envelope and content. Two things it cannot judge:

* **where the plan came from.** Anyone can edit a plan and reseal it; a plan that passes
  every check can still differ from what the task compiles to. ``costream verify PLAN
  --task TASK`` recompiles the task here and requires the same ``plan_sha256``: a
  reproducible build (the compiler is deterministic: same inputs, byte-identical plan), so
  the plan is exactly what these sources and this calibration give (:func:`check_reproduced`).
* **who made it.** When the task is not at hand, an Ed25519 signature by a key the robot's
  owner trusts is what makes a plan from elsewhere trustworthy. A platform's calibration
  can require it (``require_signature: true`` in ``profiles/platforms/<platform>.yaml``):
  then ``verify`` and ``run`` refuse any plan for that platform without
  ``--require-signature KEY.pub`` (:func:`enforce_signature_policy`).

Each refusal is a :class:`~costream_plan.errors.PlanError` (exit 2).
"""

from __future__ import annotations

from pathlib import Path

from costream_plan.errors import PlanError
from costream_plan.model import Plan


def signature_required(platform: str) -> bool:
    """Does the installed calibration of ``platform`` require signed plans?"""
    from costream_compiler.profiles import load_calibration

    return bool(load_calibration(platform).require_signature)


def enforce_signature_policy(plan: Plan, public_key: Path | None, source: str = "plan") -> None:
    """Refuse an unsigned run or verification where the platform requires signatures."""
    if public_key is None and signature_required(plan.platform.id):
        raise PlanError(
            "signature",
            f"{source}: the calibration of platform '{plan.platform.id}' requires signed plans "
            f"(profiles/platforms/{plan.platform.id}.yaml: require_signature); pass "
            "--require-signature KEY.pub with PLAN.sig beside the plan (costream compile --sign)",
        )


def check_reproduced(plan: Plan, task: Path, source: str = "plan") -> str:
    """Recompile ``task`` and require the plan's hash; return the hash.

    Raises:
        PlanError: the task compiles to another plan (naming the sources that differ), or
            does not compile (its first error).
    """
    from costream_compiler.compiler import compile_loaded
    from costream_compiler.errors import CostreamError
    from costream_compiler.loader import load_task

    try:
        fresh = compile_loaded(load_task(task), [])
    except CostreamError as e:
        raise PlanError("reproduce", f"{task}: does not compile here: {e}") from None
    if fresh.plan_sha256 == plan.plan_sha256:
        return fresh.plan_sha256
    differ = sorted(
        n
        for n in set(plan.sources) | set(fresh.sources)
        if plan.sources.get(n) != fresh.sources.get(n)
    )
    why = (
        f"these sources differ from the ones it was compiled from: {', '.join(differ)}"
        if differ
        else "the sources are the same, so the plan was edited after it was compiled "
        "(or by another compiler version)"
    )
    if plan.compiler_version != fresh.compiler_version:
        why += f"; compiler {plan.compiler_version} vs {fresh.compiler_version} here"
    raise PlanError(
        "reproduce",
        f"{source}: is not what {task} compiles to (plan sha256 {plan.plan_sha256[:12]}…, "
        f"recompiled {fresh.plan_sha256[:12]}…): {why}",
    )
