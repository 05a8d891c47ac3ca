"""The draft loop: ask, check, send the diagnostics back, until the plan verifies.

Round ``n`` keeps in the run folder:

* ``round-NN.reply.txt`` — the model's answer, verbatim;
* ``round-NN.task.yaml`` — the task file taken from it (when there was one);
* ``round-NN.plan.json`` — its plan, when it compiled;
* ``round-NN.diagnostics.json`` — what the checks said (sent back as the next message);

plus ``prompt.md`` (the first message), ``transcript.jsonl`` (every message, with the
model, the endpoint without credentials, token counts and timings; never the key) and
``summary.json``. The loop stops at the first round whose task compiles and whose plan
verifies, or when the rounds, the token budget or the time budget run out.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

from costream_compiler.draft.check import CheckResult, check_task_text, diagnostic_json, error_json
from costream_compiler.draft.client import Completion, ModelError
from costream_compiler.errors import InputError


class Model(Protocol):
    model: str
    base_url: str | None

    def complete(self, messages: list[dict[str, str]]) -> Completion: ...


@dataclass
class Limits:
    """Bounds of one draft: rounds, tokens (prompt + completion, as the server counts them,
    else characters / 4) and wall time. The time budget is checked before each request."""

    max_rounds: int = 4
    max_tokens: int = 200_000
    max_time_s: float = 600.0


@dataclass
class RoundRecord:
    round: int
    stage: str
    ok: bool
    diagnostics: int
    structured: bool
    prompt_tokens: int
    completion_tokens: int
    seconds: float
    task_file: str | None = None
    plan_file: str | None = None


@dataclass
class DraftResult:
    """How a draft ended: ``converged`` with ``task_text`` (the last round's file) or
    stopped (``stop_reason``: ``rounds``, ``tokens``, ``time``, or ``model`` when the model
    could not be asked, with ``error``) with its last diagnostics."""

    converged: bool
    stop_reason: str
    run_dir: Path
    rounds: list[RoundRecord] = field(default_factory=list)
    task_text: str | None = None
    last: CheckResult | None = None
    tokens: int = 0
    error: str | None = None  # stop_reason "model": why the model could not be asked

    def summary(self) -> dict[str, Any]:
        return {
            "converged": self.converged,
            "stop_reason": self.stop_reason,
            "rounds": [asdict(r) for r in self.rounds],
            "tokens": self.tokens,
            "error": self.error,
            "plan_sha256": self.last.plan_sha256 if self.last else None,
            "last_diagnostics": self.last.diagnostics if self.last else [],
        }


#: the first diagnostic when a reply that fails was cut off at the reply token limit
TRUNCATED = {
    "rule": "reply-truncated",
    "severity": "error",
    "file": None,
    "line": None,
    "column": None,
    "path": None,
    "message": "the reply was cut off at the reply token limit; answer with a shorter task "
    "file (a template call where one fits)",
    "choices": [],
    "suggestion": None,
}


def _tokens(n: int | None, text: str) -> int:
    from costream_compiler.prompt import estimate_tokens

    return n if n is not None else estimate_tokens(text)


def repair_message(result: CheckResult) -> str:
    """The next round's user message: the diagnostics as JSON and what to do."""
    return (
        "The task file did not pass the checks. Diagnostics:\n\n```json\n"
        + json.dumps(result.feedback(), indent=1)
        + "\n```\n\nFix what they name and answer with the whole corrected task file only."
    )


class _RunFolder:
    def __init__(self, path: Path) -> None:
        self.path = path
        path.mkdir(parents=True, exist_ok=False)
        self._transcript = path / "transcript.jsonl"

    def write(self, name: str, text: str) -> Path:
        p = self.path / name
        p.write_text(text, encoding="utf-8")
        return p

    def log(self, record: dict[str, Any]) -> None:
        with self._transcript.open("a", encoding="utf-8") as f:
            f.write(json.dumps(record, ensure_ascii=False) + "\n")


def check_reply(text: str, scene: Path, plan_out: Path) -> tuple[CheckResult, str | None]:
    """A reply checked: the result and the task file's text (``None``: no task file in it)."""
    from costream_compiler.draft.reply import parse_reply

    try:
        reply = parse_reply(text, scene.name)
    except InputError as e:
        return CheckResult(False, "reply", [diagnostic_json(d) for d in e.diagnostics]), None
    try:
        return check_task_text(reply.text, scene, plan_out), reply.text
    except InputError:
        raise  # the scene's folder cannot take a candidate: the user's problem, not the model's
    except Exception as e:  # a compiler bug on odd input is reported, not a crash of the loop
        return CheckResult(False, "compile", [error_json(e)]), reply.text


def draft(
    prompt: str,
    scene: Path,
    model: Model,
    run_dir: Path,
    limits: Limits | None = None,
    echo: Callable[[str], None] = lambda s: None,
) -> DraftResult:
    """Run the rounds; everything is kept in ``run_dir`` (created, must not exist)."""
    from costream_compiler.draft.client import public_url

    limits = limits or Limits()
    folder = _RunFolder(run_dir)
    folder.write("prompt.md", prompt)
    messages = [{"role": "user", "content": prompt}]
    folder.log(
        {
            "event": "start",
            "model": model.model,
            "base_url": public_url(model.base_url),
            "scene": str(scene),
            "limits": asdict(limits),
        }
    )
    result = DraftResult(False, "rounds", run_dir)
    t0 = time.monotonic()
    for n in range(1, limits.max_rounds + 1):
        if time.monotonic() - t0 > limits.max_time_s:
            result.stop_reason = "time"
            break
        if result.tokens >= limits.max_tokens:
            result.stop_reason = "tokens"
            break
        t_round = time.monotonic()
        folder.log({"role": "user", "round": n, "content": messages[-1]["content"]})
        try:
            c = model.complete(messages)
        except ModelError as e:
            result.stop_reason, result.error = "model", str(e)
            folder.log({"event": "model-error", "round": n, "message": str(e)})
            break
        ptok = _tokens(c.prompt_tokens, "".join(m["content"] for m in messages))
        ctok = _tokens(c.completion_tokens, c.text)
        result.tokens += ptok + ctok
        stem = f"round-{n:02d}"
        folder.write(f"{stem}.reply.txt", c.text)
        folder.log(
            {
                "role": "assistant",
                "round": n,
                "content": c.text,
                "structured": c.structured,
                "finish_reason": c.finish_reason,
                "prompt_tokens": c.prompt_tokens,
                "completion_tokens": c.completion_tokens,
            }
        )
        plan_out = run_dir / f"{stem}.plan.json"
        checked, task_text = check_reply(c.text, scene, plan_out)
        if c.finish_reason == "length" and not checked.ok:
            checked.diagnostics.insert(0, TRUNCATED)
        task_file = folder.write(f"{stem}.task.yaml", task_text) if task_text else None
        folder.write(f"{stem}.diagnostics.json", json.dumps(checked.feedback(), indent=2) + "\n")
        rec = RoundRecord(
            n,
            checked.stage,
            checked.ok,
            len(checked.diagnostics),
            c.structured,
            ptok,
            ctok,
            round(time.monotonic() - t_round, 3),
            task_file.name if task_file else None,
            plan_out.name if plan_out.exists() else None,
        )
        result.rounds.append(rec)
        result.last = checked
        echo(_round_line(rec, checked))
        if checked.ok:
            result.converged, result.stop_reason, result.task_text = True, "ok", task_text
            break
        feedback = repair_message(checked)
        messages += [
            {"role": "assistant", "content": c.text},
            {"role": "user", "content": feedback},
        ]
    else:
        result.stop_reason = "rounds"
    folder.log(
        {
            "event": "end",
            **{
                k: v
                for k, v in result.summary().items()
                if k in ("converged", "stop_reason", "tokens")
            },
        }
    )
    folder.write("summary.json", json.dumps(result.summary(), indent=2) + "\n")
    return result


def _round_line(rec: RoundRecord, checked: CheckResult) -> str:
    if checked.ok:
        warn = f", {rec.diagnostics} lint warning(s)" if rec.diagnostics else ""
        return f"round {rec.round}: compiles and verifies ({len(checked.stages)} stages{warn})"
    first = checked.diagnostics[0] if checked.diagnostics else {}
    where = f" at {first['path']}" if first.get("path") else ""
    return (
        f"round {rec.round}: {checked.stage} failed, {rec.diagnostics} diagnostic(s); "
        f"first: [{first.get('rule')}]{where} {first.get('message', '')}"
    )
