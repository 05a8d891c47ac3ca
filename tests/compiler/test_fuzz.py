"""Seeded mutation fuzzing of every example's task and scene files through the CLI.

Each mutant (tests/compiler/fuzz_mutations.py: deleted keys, wrong types, extreme and
non-finite numbers, unicode and control characters, unknown keys, dangling references,
duplicate names, huge lists, deep nesting, aliases and tags, truncation, bad bytes) is
compiled (and every second one linted) in-process through the real CLI (typer's CliRunner: the real
compiler, solver and sampler, no mocks) and must:

* exit 0, 1 or 2 (never an exception, never a traceback);
* on failure leave an existing plan byte-identical and no temp file behind;
* name a file:line:col or a field path in every error (text), a line in every GitHub
  annotation (lint), a file plus line or path in every JSON error;
* finish within a time bound.

``COSTREAM_FUZZ_MUTANTS`` sets the number of mutants (default 1000), ``COSTREAM_FUZZ_SEED``
the base seed, ``COSTREAM_FUZZ_LINT_EVERY=1`` lints every mutant; a failure message names
the seed that reproduces it.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from tests.compiler.fuzz_mutations import mutate
from tests.conftest import EXAMPLES

N_MUTANTS = int(os.environ.get("COSTREAM_FUZZ_MUTANTS", "1000"))
BASE_SEED = int(os.environ.get("COSTREAM_FUZZ_SEED", "12"))
#: Per-mutant wall-time bound (compile plus lint) on a shared 2-core machine.
MAX_MUTANT_S = 20.0
SENTINEL = '{"existing": "plan"}\n'
#: Every mutant is compiled; every LINT_EVERY-th is linted too (lint shares the loader, so
#: this halves the suite's time while still linting hundreds of mutants per run).
LINT_EVERY = int(os.environ.get("COSTREAM_FUZZ_LINT_EVERY", "2"))

#: A located error line: "file:line:col: ..." or "file: path.to[3].field: ...".
_LOCATED = re.compile(r"^\S.*?:\d+:\d+: |^\S+?: [A-Za-z_][\w\-]*(\[\d+\]|\.[\w\-]+)*: ")
_ANNOTATION = re.compile(r"^::(error|warning|notice) file=[^,]+,line=\d+")
#: The lines under a located error: the source line, its caret, a "did you mean" help.
_SNIPPET = re.compile(r"^(\d+ )?\|( |$)|^= help: ")


def _targets() -> list[tuple[str, str]]:
    """(example, file) pairs: each example's task.yaml and its scene file if separate."""
    out = []
    for d in sorted(p for p in EXAMPLES.iterdir() if (p / "task.yaml").is_file()):
        out.append((d.name, "task.yaml"))
        if (d / "scene.yaml").is_file():
            out.append((d.name, "scene.yaml"))
    return out


TARGETS = _targets()
#: The tracked example compiles in ~2 s (its keypoint tracks); fuzz it less often.
WEIGHTS = [0.15 if ex == "drill_insertion_tracked" else 1.0 for ex, _ in TARGETS]


def _check_text_errors(output: str, seed: int) -> None:
    body = output.removeprefix("error:").strip()
    for line in body.splitlines():
        line = line.removeprefix("error: ").strip()
        if line and not _SNIPPET.match(line):
            assert _LOCATED.match(line), f"seed {seed}: unlocated error line: {line!r}"


def _check_json_errors(output: str, seed: int) -> None:
    doc = json.loads(output)
    assert doc["ok"] is False and doc["errors"], f"seed {seed}: {output}"
    for e in doc["errors"]:
        assert e.get("file") and (e.get("line") or e.get("path")), f"seed {seed}: {e}"


def _check_lint(output: str, code: int, seed: int) -> None:
    for line in output.splitlines():
        if line.startswith("::"):
            assert _ANNOTATION.match(line), f"seed {seed}: annotation without line=: {line!r}"
    if code != 0:
        assert any(ln.startswith("::") for ln in output.splitlines()), f"seed {seed}: {output}"


def run_mutant(work: dict[str, Path], seed: int, runner: CliRunner) -> tuple[int, list[str]]:
    """Mutate one file of one example (chosen by ``seed``), compile and lint it, check."""
    rng = random.Random(seed)
    example, fname = rng.choices(TARGETS, WEIGHTS)[0]
    folder = work[example]
    target = folder / fname
    original = (EXAMPLES / example / fname).read_text(encoding="utf-8")
    raw, ops = mutate(rng, original)
    target.write_bytes(raw)
    plan = folder / "plan.json"
    plan.write_text(SENTINEL)
    fmt = rng.choice(("text", "json"))
    t0 = time.perf_counter()
    try:
        r = runner.invoke(
            app, ["compile", str(folder / "task.yaml"), "-o", str(plan), "--format", fmt]
        )
        what = f"seed {seed} ({example}/{fname}: {', '.join(ops)})"
        assert r.exception is None or isinstance(r.exception, SystemExit), (
            f"{what}: {type(r.exception).__name__}: {r.exception}"
        )
        assert r.exit_code in (0, 1, 2), f"{what}: exit {r.exit_code}: {r.output}"
        assert "Traceback" not in r.output, f"{what}: {r.output}"
        leftovers = [p.name for p in folder.iterdir() if p.name.startswith(".plan.json.")]
        assert not leftovers, f"{what}: temp files left: {leftovers}"
        if r.exit_code == 0:
            assert plan.read_text() != SENTINEL, f"{what}: exit 0 but no plan written"
        else:
            assert plan.read_text() == SENTINEL, f"{what}: a failed compile touched the plan"
            if fmt == "json":
                _check_json_errors(r.stdout, seed)
            else:
                _check_text_errors(r.output, seed)
        if seed % LINT_EVERY == 0:
            lint = runner.invoke(app, ["lint", str(folder / "task.yaml"), "--format", "github"])
            assert lint.exception is None or isinstance(lint.exception, SystemExit), (
                f"{what}: lint raised {type(lint.exception).__name__}: {lint.exception}"
            )
            assert lint.exit_code in (0, 1, 2), f"{what}: lint exit {lint.exit_code}"
            _check_lint(lint.output, lint.exit_code, seed)
        elapsed = time.perf_counter() - t0
        assert elapsed < MAX_MUTANT_S, f"{what}: took {elapsed:.1f} s"
    finally:
        target.write_text(original, encoding="utf-8")
    return r.exit_code, ops


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fuzz")
    out = {}
    for example in {ex for ex, _ in TARGETS}:
        shutil.copytree(EXAMPLES / example, root / example)
        for f in (root / example).glob("plan*.json"):
            f.unlink()
        out[example] = root / example
    return out


@pytest.fixture
def runner(monkeypatch: pytest.MonkeyPatch) -> CliRunner:
    """A CliRunner that builds the click command once: typer rebuilds it from the
    signatures on every invoke (~80 ms), which would be most of a mutant's time."""
    import typer.main
    import typer.testing

    command = typer.main.get_command(app)
    monkeypatch.setattr(typer.testing, "_get_command", lambda _app: command)
    return CliRunner()


def test_fuzz_compile_and_lint(work: dict[str, Path], runner: CliRunner) -> None:
    codes: dict[int, int] = {}
    t0 = time.perf_counter()
    for i in range(N_MUTANTS):
        code, _ = run_mutant(work, BASE_SEED * 1_000_003 + i, runner)
        codes[code] = codes.get(code, 0) + 1
    elapsed = time.perf_counter() - t0
    # the fuzzer must exercise both paths: refused mutants and ones that still compile
    assert codes.get(2, 0) > N_MUTANTS * 0.3 and codes.get(0, 0) > 0, codes
    print(f"\nfuzz: {N_MUTANTS} mutants in {elapsed:.1f} s, exit codes {codes}")
