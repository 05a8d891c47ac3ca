"""What `verify` adds with the compiler at hand (costream_compiler/plan_policy.py), and the
messages of issue #35: `verify --task` recompiles and requires the same hash; a platform
whose calibration sets `require_signature` refuses unsigned plans in `verify` and `run`;
long values are shortened and control characters escaped in every message."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler import profiles
from costream_compiler.cli import app
from costream_plan.io import plan_hash
from costream_plan.text import escape_controls, safe_message
from tests.compiler.test_cli_bad_input import edit
from tests.conftest import EXAMPLES

runner = CliRunner()


@pytest.fixture
def press(tmp_path: Path) -> tuple[Path, Path]:
    d = tmp_path / "press"
    shutil.copytree(EXAMPLES / "press_button", d)
    plan = tmp_path / "plan.json"
    assert runner.invoke(app, ["compile", str(d / "task.yaml"), "-o", str(plan)]).exit_code == 0
    return d / "task.yaml", plan


def test_verify_task_reproduces_the_plan(press: tuple[Path, Path]) -> None:
    task, plan = press
    r = runner.invoke(app, ["verify", str(plan), "--task", str(task)])
    assert r.exit_code == 0 and "reproduced from" in r.output, r.output


def test_verify_task_refuses_a_plan_the_task_does_not_compile_to(
    press: tuple[Path, Path],
) -> None:
    task, plan = press
    edit(task, "stiffness: 800.0", "stiffness: 900.0")  # the source changed since
    r = runner.invoke(app, ["verify", str(plan), "--task", str(task)])
    assert r.exit_code == 2 and "these sources differ" in r.output and "task.yaml" in r.output


def test_verify_task_refuses_a_resealed_edit_inside_every_check(press: tuple[Path, Path]) -> None:
    task, plan = press
    d = json.loads(plan.read_text())
    d["instruction"] = "Press the push button on the panel, twice."  # harmless, yet not built
    plan.write_text(json.dumps(d | {"plan_sha256": plan_hash(d)}))
    assert runner.invoke(app, ["verify", str(plan)]).exit_code == 0  # every check passes
    r = runner.invoke(app, ["verify", str(plan), "--task", str(task)])
    assert r.exit_code == 2 and "edited after it was compiled" in r.output, r.output


@pytest.fixture
def signing_platform(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The installed platform files, with franka_panda requiring signatures."""
    d = tmp_path / "platforms"
    shutil.copytree(profiles.PLATFORMS_DIR, d)
    edit(d / "franka_panda.yaml", "require_signature: false", "require_signature: true")
    monkeypatch.setattr(profiles, "PLATFORMS_DIR", d)
    profiles.load_calibration.cache_clear()
    yield d
    profiles.load_calibration.cache_clear()


def test_a_platform_can_require_signatures(tmp_path: Path, signing_platform: Path) -> None:
    key = tmp_path / "key"
    assert runner.invoke(app, ["keygen", str(key)]).exit_code == 0
    task = str(EXAMPLES / "press_button/task.yaml")
    plan = tmp_path / "plan.json"
    assert runner.invoke(app, ["compile", task, "-o", str(plan), "--sign", str(key)]).exit_code == 0
    for cmd in (["verify", str(plan)], ["run", str(plan), "--sim"]):
        r = runner.invoke(app, cmd)
        assert r.exit_code == 2 and "requires signed plans" in r.output, r.output
    r = runner.invoke(app, ["verify", str(plan), "--require-signature", f"{key}.pub"])
    assert r.exit_code == 0 and "signature ok" in r.output, r.output


def test_long_values_are_shortened_and_controls_escaped(tmp_path: Path) -> None:
    d = tmp_path / "drill"
    shutil.copytree(EXAMPLES / "drill_insertion", d)
    edit(d / "task.yaml", "kind: grasp", "kind: " + "g" * 100_000)
    r = runner.invoke(app, ["compile", str(d / "task.yaml"), "-o", str(tmp_path / "p.json")])
    assert r.exit_code == 2
    assert len(r.output) < 2000 and "characters)…" in r.output, len(r.output)
    assert escape_controls("a\x1b[31mb\tc\n") == "a\\x1b[31mb\tc\n"
    assert "\x1b" not in safe_message("error: \x1b]0;owned\x07")
