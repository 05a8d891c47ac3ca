"""Plan files: canonical JSON, the sha256 seal, and reading a file into a :class:`Plan`.

A plan's hash is the sha256 of the canonical JSON (sorted keys, no whitespace, UTF-8, no
NaN) of the plan without its ``plan_sha256`` field; the file is that canonical JSON plus a
newline, so the same inputs give byte-identical files. The hash proves integrity only:
anyone can reseal an edited plan, which is why the runtime checks every number against its
own safety envelope (``costream_runtime.envelope``) and can require a signature
(:mod:`costream_plan.signing`).

:func:`read_plan` never raises anything but :class:`PlanError`: special files, oversized
or deeply nested files, invalid UTF-8 or JSON (with line and column), ``NaN``/``Infinity``
literals or numbers that overflow to infinity, an unknown schema version, a hash mismatch
and every structural problem (with its JSON path) are each refused with a message.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from costream_plan.errors import PlanError
from costream_plan.model import PLAN_SCHEMA_VERSION, Plan
from costream_plan.safe_io import SafeIOError, read_text_file

MAX_PLAN_BYTES = 64 * 1024 * 1024
"""A plan is a few hundred kB; anything beyond this is not a plan (and is not read)."""
MAX_NESTING = 32
"""The plan's own nesting is 8 levels; deeper JSON is refused before it is parsed."""

_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)


def canonical_json(obj: Any) -> str:
    return json.dumps(
        obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    )


def plan_hash(plan: dict[str, Any]) -> str:
    body = {k: v for k, v in plan.items() if k != "plan_sha256"}
    return hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()


def seal(plan: dict[str, Any]) -> Plan:
    """Validate a plan body into a :class:`Plan` and seal it: the hash is taken over the
    model's own canonical JSON, which is exactly what the file will hold."""
    body = {**plan, "plan_sha256": "0" * 64}
    try:
        text = canonical_json(body)
    except ValueError as e:  # NaN or infinity somewhere in the body
        raise PlanError("non-finite", f"plan: {e}") from None
    model = parse_plan_text(text, "plan", check_hash=False)
    digest = plan_hash(model.model_dump(mode="json"))
    return model.model_copy(update={"plan_sha256": digest})


def plan_json(plan: Plan) -> str:
    """The plan file's text: canonical JSON and a newline."""
    return canonical_json(plan.model_dump(mode="json")) + "\n"


def read_text_capped(path: Path, what: str = "plan", max_bytes: int = MAX_PLAN_BYTES) -> str:
    """UTF-8 text of a regular file of at most ``max_bytes``, read with
    :func:`costream_plan.safe_io.read_text_file` (no special files, the cap counted while
    reading); every problem becomes a :class:`PlanError`."""
    try:
        return read_text_file(path, what=f"{what} file", max_bytes=max_bytes)
    except SafeIOError as e:
        reason = {"missing-file": "missing", "not-regular": "not-a-file"}.get(e.code, e.code)
        raise PlanError(reason, str(e)) from None


def _nesting_depth(text: str) -> int:
    body = _STRING.sub('""', text)
    depth = best = 0
    for ch in re.findall(r"[\[\]{}]", body):
        depth += 1 if ch in "[{" else -1
        best = max(best, depth)
    return best


def _reject_constant(name: str) -> float:
    raise ValueError(f"the literal {name} is not a number a plan may carry")


def _finite_float(text: str) -> float:
    v = float(text)
    if v in (float("inf"), float("-inf")):
        raise ValueError(f"the number {text} overflows to infinity")
    return v


def _line_col(text: str, pos: int) -> tuple[int, int]:
    line = text.count("\n", 0, pos) + 1
    return line, pos - (text.rfind("\n", 0, pos) + 1) + 1


def json_path(loc: tuple[Any, ...], raw: Any) -> str:
    """``stages[3].bounds.force_n`` for a pydantic error location, walking the raw JSON so
    the tag pydantic inserts for a discriminated union member (``excess_force``) is dropped."""
    out, node = "", raw
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
            node = node[p] if isinstance(node, list) and -len(node) <= p < len(node) else None
        elif (
            isinstance(node, dict) and p not in node and p in (node.get("type"), node.get("action"))
        ):
            continue
        else:
            out += ("." if out else "") + str(p)
            node = node.get(p) if isinstance(node, dict) else None
    return out or "(plan)"


def _schema_problems(e: ValidationError, raw: Any) -> list[str]:
    out = []
    for err in e.errors(include_url=False)[:50]:
        got = err.get("input")
        shown = "" if isinstance(got, dict | list) else f" (got {json.dumps(got)[:60]})"
        out.append(f"{json_path(tuple(err['loc']), raw)}: {err['msg']}{shown}")
    if e.error_count() > 50:
        out.append(f"... and {e.error_count() - 50} more")
    return out


def parse_plan_text(text: str, source: str = "plan", check_hash: bool = True) -> Plan:
    """Parse and validate a plan file's text. Raises :class:`PlanError` with a location."""
    depth = _nesting_depth(text)
    if depth > MAX_NESTING:
        raise PlanError(
            "schema", f"{source}: JSON nested {depth} levels deep; a plan nests at most "
            f"{MAX_NESTING}"
        )  # fmt: skip
    try:
        raw = json.loads(text, parse_constant=_reject_constant, parse_float=_finite_float)
    except json.JSONDecodeError as e:
        raise PlanError(
            "not-json", f"{source}:{e.lineno}:{e.colno}: not valid JSON: {e.msg}"
        ) from None
    except ValueError as e:
        raise PlanError("non-finite", f"{source}: {e}") from None
    if not isinstance(raw, dict):
        raise PlanError("not-json", f"{source}: a plan is a JSON object")
    version = raw.get("schema_version")
    if version != PLAN_SCHEMA_VERSION:
        raise PlanError(
            "schema-version",
            f"{source}: unknown plan schema version {json.dumps(version)[:40]}; this runtime "
            f"reads {PLAN_SCHEMA_VERSION} (recompile the task)",
        )
    if check_hash:
        stored, actual = raw.get("plan_sha256"), plan_hash(raw)
        if stored != actual:
            raise PlanError(
                "tampered",
                f"{source}: plan hash mismatch (stored {str(stored)[:12]}…, content "
                f"{actual[:12]}…): the plan was modified after compilation; recompile it",
            )
    try:
        return Plan.model_validate_json(text)
    except ValidationError as e:
        raise PlanError(
            "schema", f"{source}: not a valid plan ({e.error_count()} problems)",
            _schema_problems(e, raw),
        ) from None  # fmt: skip


def read_plan(path: Path) -> Plan:
    """Read, hash-check and validate a plan file."""
    return parse_plan_text(read_text_capped(Path(path)), str(path))
