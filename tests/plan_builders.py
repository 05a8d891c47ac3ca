"""Build typed plan packets for tests: from a compiled example, with fields overridden.

Unit tests of the runtime need stage packets with particular numbers; they start from a
stage the real compiler produced and change only what the test is about, then validate the
result into the typed model (``costream_plan.model``) exactly as a plan file is read.
"""

from __future__ import annotations

import copy
import json
from functools import lru_cache
from typing import Any

from pydantic import TypeAdapter

from costream_plan.model import (
    Controller,
    FailureGuard,
    Ownership,
    Plan,
    RecoveryRule,
    Stage,
    SuccessGuard,
)
from tests.conftest import EXAMPLES


@lru_cache(maxsize=8)
def _compiled(example: str) -> str:
    from costream_compiler.compiler import compile_task

    return json.dumps(compile_task(EXAMPLES / example / "task.yaml").model_dump(mode="json"))


def plan_dict(example: str = "drill_insertion") -> dict[str, Any]:
    """A fresh, mutable copy of an example's compiled plan."""
    return json.loads(_compiled(example))


def stage_dict(name: str = "insert", example: str = "drill_insertion") -> dict[str, Any]:
    """A fresh, mutable copy of one compiled stage packet."""
    return copy.deepcopy(next(s for s in plan_dict(example)["stages"] if s["name"] == name))


def to_stage(d: dict[str, Any]) -> Stage:
    return Stage.model_validate_json(json.dumps(d))


def to_plan(d: dict[str, Any]) -> Plan:
    return Plan.model_validate_json(json.dumps(d))


def success_guard(d: dict[str, Any]) -> Any:
    return TypeAdapter(SuccessGuard).validate_json(json.dumps(d))


def failure_guard(d: dict[str, Any]) -> Any:
    return TypeAdapter(FailureGuard).validate_json(json.dumps(d))


def recovery_rule(d: dict[str, Any]) -> Any:
    return TypeAdapter(RecoveryRule).validate_json(json.dumps(d))


def controller(d: dict[str, Any]) -> Controller:
    """A controller packet: the compiled insert stage's, with ``d``'s fields replaced."""
    return Controller.model_validate_json(json.dumps(stage_dict()["controller"] | d))


def ownership(motion=("x", "y", "z", "rx", "ry", "rz"), residual=(), force=()) -> Ownership:
    return Ownership(motion=tuple(motion), residual=tuple(residual), force=tuple(force))


AXES = ("x", "y", "z", "rx", "ry", "rz")


def axes_of(mask: list[bool]) -> list[str]:
    return [a for a, m in zip(AXES, mask, strict=True) if m]
