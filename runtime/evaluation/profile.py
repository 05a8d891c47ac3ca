"""The evaluation profile of a platform: ranges a trial draws from, and the judge's tolerances.

One file per platform, ``profiles/evaluation/<platform>.yaml`` (sources in its comments). A
task's optional ``evaluation:`` block overrides values key by key (same shape).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from costream_compiler.data import data_dir
from costream_compiler.yaml_loader import load_yaml_file
from costream_runtime.success import JudgeTolerances


def profile_path(platform: str) -> Path:
    """The evaluation profile file of ``platform``."""
    return data_dir("profiles") / "evaluation" / f"{platform}.yaml"


def available() -> list[str]:
    """Platforms that have an evaluation profile."""
    return sorted(p.stem for p in (data_dir("profiles") / "evaluation").glob("*.yaml"))


def _merge(base: dict[str, Any], over: dict[str, Any], where: str) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if k not in base:
            raise ValueError(f"{where}.{k}: unknown key; valid choices: {', '.join(sorted(base))}")
        out[k] = _merge(base[k], v, f"{where}.{k}") if isinstance(base[k], dict) else v
    return out


def load_profile(platform: str, override: dict[str, Any] | None = None) -> dict[str, Any]:
    """The profile of ``platform`` with a task's ``evaluation:`` block applied."""
    path = profile_path(platform)
    if not path.is_file():
        raise ValueError(
            f"no evaluation profile for platform {platform!r}; valid choices: "
            f"{', '.join(available())}"
        )
    prof = load_yaml_file(path).data
    return _merge(prof, override or {}, "evaluation") if override else prof


def judge_tolerances(plan: dict[str, Any]) -> JudgeTolerances:
    """The judge's tolerances for a plan's platform (defaults when it has no profile)."""
    platform = plan.get("platform", {}).get("id", "")
    if not profile_path(platform).is_file():
        return JudgeTolerances()
    return JudgeTolerances.from_dict(load_profile(platform).get("judge"))
