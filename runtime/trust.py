"""What the runtime checks before it moves anything: :func:`load_trusted_plan`.

1. the file is a regular file of bounded size, valid UTF-8 JSON without ``NaN``/``Infinity``
   and of bounded nesting (:func:`costream_plan.io.read_plan`);
2. its schema version is one this runtime reads and its sha256 matches its content;
3. it is a valid :class:`~costream_plan.model.Plan` (every problem with its JSON path);
4. optionally, a detached Ed25519 signature by a required key (:mod:`costream_plan.signing`);
5. every number lies inside this runtime's safety envelope for the plan's platform
   (:mod:`costream_runtime.envelope`), and the guards it requires are present.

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
    return plan
