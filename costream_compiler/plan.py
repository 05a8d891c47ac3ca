"""Frozen control plans: canonical JSON, a sha256 over it, and the verifier.

A plan holds everything the runtime needs and no reference back to YAML. Its hash is the
sha256 of the canonical JSON (sorted keys, no whitespace, UTF-8) of the plan without the
``plan_sha256`` field. The file itself is that canonical JSON plus a newline, so the same
inputs give byte-identical files.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

from costream_compiler.errors import PlanVerificationError
from costream_compiler.safe_io import write_text_atomic

PLAN_SCHEMA_VERSION = "costream.plan/1"
SUPPORTED_SCHEMA_VERSIONS = (PLAN_SCHEMA_VERSION,)


def _check_finite(obj: Any, path: str = "") -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"non-finite number in plan at {path}")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _check_finite(v, f"{path}[{i}]")


def canonical_json(obj: Any) -> str:
    return json.dumps(
        obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    )


def plan_hash(plan: dict[str, Any]) -> str:
    body = {k: v for k, v in plan.items() if k != "plan_sha256"}
    return hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()


def seal(plan: dict[str, Any]) -> dict[str, Any]:
    _check_finite(plan)
    out = dict(plan)
    out["plan_sha256"] = plan_hash(out)
    return out


def write_atomic(path: Path, text: str) -> None:
    """Write via a temp file in the same folder and rename: never a partial file.

    Only a regular file or a new name in an existing folder is written
    (:func:`costream_compiler.safe_io.write_text_atomic`; raises its ``SafeIOError``).
    """
    write_text_atomic(path, text, what="plan file")


def write_plan(plan: dict[str, Any], path: Path) -> None:
    write_atomic(path, canonical_json(plan) + "\n")


def read_plan(path: Path) -> dict[str, Any]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanVerificationError("missing", f"{path}: plan file not found") from None
    except UnicodeDecodeError:
        raise PlanVerificationError("not-json", f"{path}: not a UTF-8 JSON plan") from None
    try:
        plan = json.loads(text)
    except json.JSONDecodeError as e:
        raise PlanVerificationError(
            "not-json", f"{path}:{e.lineno}:{e.colno}: not valid JSON: {e.msg}"
        ) from None
    if not isinstance(plan, dict):
        raise PlanVerificationError("not-json", f"{path}: a plan is a JSON object")
    return plan


def verify_plan(
    plan: dict[str, Any], source: str = "plan", check_calibration: bool = True
) -> dict[str, Any]:
    """Refuse an unknown schema version, a tampered plan, or one for another calibration."""
    version = plan.get("schema_version")
    if version not in SUPPORTED_SCHEMA_VERSIONS:
        raise PlanVerificationError(
            "schema-version",
            f"{source}: unknown plan schema version {version!r}; this runtime reads "
            f"{', '.join(SUPPORTED_SCHEMA_VERSIONS)} (recompile the task)",
        )
    stored = plan.get("plan_sha256")
    actual = plan_hash(plan)
    if stored != actual:
        raise PlanVerificationError(
            "tampered",
            f"{source}: plan hash mismatch (stored {str(stored)[:12]}…, content "
            f"{actual[:12]}…): the plan was modified after compilation; recompile it",
        )
    if check_calibration:
        from costream_compiler.profiles import available_platforms, calibration_sha256

        platform = plan.get("platform", {}).get("id")
        if platform not in available_platforms():
            raise PlanVerificationError(
                "platform",
                f"{source}: plan was compiled for platform {platform!r}, which has no "
                f"calibration here; available: {', '.join(available_platforms())}",
            )
        want = calibration_sha256(platform)
        got = plan["platform"].get("calibration_sha256")
        if got != want:
            raise PlanVerificationError(
                "calibration",
                f"{source}: plan was compiled against calibration {str(got)[:12]}… of "
                f"'{platform}' but the installed calibration is {want[:12]}…; recompile",
            )
    return plan


def load_verified_plan(path: Path, platform: str | None = None) -> dict[str, Any]:
    plan = verify_plan(read_plan(path), str(path))
    if platform is not None and plan["platform"]["id"] != platform:
        raise PlanVerificationError(
            "platform", f"{path}: plan is for platform '{plan['platform']['id']}', not '{platform}'"
        )
    return plan
