"""What the runtime checks before it moves anything: :func:`load_trusted_plan`.

1. the file is a regular file of bounded size, valid UTF-8 JSON without ``NaN``/``Infinity``
   and of bounded nesting (:func:`costream_plan.io.read_plan`);
2. its schema version is one this runtime reads and its sha256 matches its content;
3. it is a valid :class:`~costream_plan.model.Plan` (every problem with its JSON path);
4. optionally, a detached Ed25519 signature by a required key (:mod:`costream_plan.signing`);
5. every number lies inside this runtime's safety envelope for the plan's platform
   (:mod:`costream_runtime.envelope`), and the guards it requires are present;
6. its content is safe to run as far as the plan's own scene can tell
   (:mod:`costream_runtime.plan_content`): no commanded point inside a fixed solid or below
   the table beyond a planned contact, tool offsets within the held part, the hand never
   opened under a held part, an excess-force guard on every stage that approaches or
   touches, and a scene the world builder makes without opening any file.

Each failure is a :class:`~costream_plan.errors.PlanError` (exit code 2) naming what is wrong.
This module imports nothing from the compiler: the runtime runs a plan without it.
"""

from __future__ import annotations

from pathlib import Path

from costream_plan.errors import PlanError
from costream_plan.io import read_plan
from costream_plan.model import Plan
from costream_runtime.envelope import enforce, load_envelope


def load_trusted_plan(
    path: Path,
    platform: str | None = None,
    public_key: Path | None = None,
    signature: Path | None = None,
) -> Plan:
    """Read and check a plan file; see the module docstring for the checks, in order."""
    plan = read_plan(Path(path))
    if platform is not None and plan.platform.id != platform:
        raise PlanError(
            "platform", f"{path}: plan is for platform '{plan.platform.id}', not '{platform}'"
        )
    if public_key is not None:
        from costream_plan.signing import signature_path, verify_signature

        verify_signature(plan.plan_sha256, signature or signature_path(Path(path)), public_key)
    load_envelope(plan.platform.id)  # refuses a platform this runtime has no envelope for
    enforce(plan, str(path))
    enforce_content(plan, str(path))
    return plan


def enforce_content(plan: Plan, source: str = "plan") -> None:
    """Raise :class:`PlanError` (exit 2) listing every problem of the plan's content."""
    from costream_runtime.plan_content import content_problems

    problems = content_problems(plan)
    if problems:
        shown = problems[:50] + (
            [f"... and {len(problems) - 50} more"] if len(problems) > 50 else []
        )
        raise PlanError(
            "content",
            f"{source}: refused before any motion: {len(problems)} problem(s) with what the "
            "plan commands (runtime/plan_content.py)",
            shown,
        )
