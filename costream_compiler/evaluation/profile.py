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
from costream_plan.model import Plan
from costream_runtime.success import JudgeTolerances


def profile_path(platform: str) -> Path:
    """The evaluation profile file of ``platform``."""
    return data_dir("profiles") / "evaluation" / f"{platform}.yaml"


def available() -> list[str]:
    """Platforms that have an evaluation profile."""
    return sorted(p.stem for p in (data_dir("profiles") / "evaluation").glob("*.yaml"))


class OverrideError(ValueError):
    """A bad key or value in a task's ``evaluation:`` block, with its YAML path."""

    def __init__(self, path: tuple[str, ...], message: str, choices: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.path = path
        self.choices = choices


def _merge(base: dict[str, Any], over: Any, where: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(over, dict):
        raise OverrideError(where, "expected a mapping like the evaluation profile's")
    out = copy.deepcopy(base)
    for k, v in over.items():
        path = (*where, k)
        if k not in base:
            raise OverrideError(path, "unknown key", tuple(sorted(base)))
        if isinstance(base[k], dict):
            out[k] = _merge(base[k], v, path)
        elif not isinstance(v, type(base[k])) and not (
            isinstance(base[k], float) and isinstance(v, int) and not isinstance(v, bool)
        ):
            raise OverrideError(path, f"expected {type(base[k]).__name__} like {base[k]!r}")
        elif isinstance(v, list) and len(v) != len(base[k]):
            raise OverrideError(path, f"expected {len(base[k])} values like {base[k]!r}")
        else:
            out[k] = v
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
    return _merge(prof, override, ("evaluation",)) if override is not None else prof


def load_task_profile(task: Path, platform: str) -> dict[str, Any]:
    """The evaluation profile for one task file: the platform's, with the task's optional
    ``evaluation:`` block applied. A bad block raises ValueError naming file, line, column
    and YAML path."""
    ly = load_yaml_file(Path(task))
    try:
        return load_profile(platform, ly.data.get("evaluation"))
    except OverrideError as e:
        from costream_compiler.errors import Diagnostic

        unknown_key = bool(e.choices)
        loc = ly.location(e.path, at_key=unknown_key)
        given = str(e.path[-1]) if unknown_key else None
        diag = Diagnostic(str(e), loc, choices=e.choices, given=given)
        raise ValueError(diag.render_full()) from None


def judge_tolerances(plan: Plan) -> JudgeTolerances:
    """The judge's tolerances for a plan's platform (defaults when it has no profile)."""
    platform = plan.platform.id
    if not profile_path(platform).is_file():
        return JudgeTolerances()
    return JudgeTolerances.from_dict(load_profile(platform).get("judge"))
