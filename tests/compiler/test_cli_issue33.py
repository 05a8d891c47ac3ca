"""Issue #33's CLI friction points, each through the real CLI and compiler."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.templates import available_templates, template_info
from tests.conftest import EXAMPLES

runner = CliRunner()
ROOT = EXAMPLES.parent


def _help(*args: str) -> str:
    r = runner.invoke(app, [*args, "--help"], env={"COLUMNS": "200"}, terminal_width=200)
    assert r.exit_code == 0, r.output
    return r.output


def test_run_help_keeps_bracketed_extras_and_explains_perturb() -> None:
    text = _help("run")
    assert "costream[franka]" in text  # Rich markup used to eat "[franka]"
    assert "rotate:DEGdeg@STAGE+Ts" in text
    assert "turn the held part in the grasp by DEG degrees, T seconds into stage STAGE" in text
    assert "default: runs/NAME/" in text


def test_run_default_folder_is_runs_name() -> None:
    from costream_compiler.cli_templates import default_run_dir

    assert default_run_dir(Path("runs/drill_insertion.plan.json")) == Path("runs/drill_insertion")
    assert default_run_dir(Path("/x/y/p.json")) == Path("runs/p")


def test_compile_platform_overrides_the_tasks(tmp_path: Path) -> None:
    task = EXAMPLES / "drill_insertion" / "task.yaml"
    assert "platform: franka_panda" in task.read_text()
    out = tmp_path / "fr3.plan.json"
    r = runner.invoke(app, ["compile", str(task), "--platform", "franka_fr3", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert json.loads(out.read_text())["platform"]["id"] == "franka_fr3"
    bad = tmp_path / "bad.plan.json"
    r = runner.invoke(app, ["compile", str(task), "--platform", "franka_fr4", "-o", str(bad)])
    assert r.exit_code == 2 and not bad.exists()
    assert "valid choices: franka_fr3, franka_panda" in r.output
    assert "did you mean 'franka_fr3'?" in r.output
    assert "--platform NAME" in _help("compile") or "--platform" in _help("compile")


def test_templates_lists_and_documents_each_template() -> None:
    r = runner.invoke(app, ["templates"])
    assert r.exit_code == 0
    for name in available_templates():
        assert re.search(rf"^{name} ", r.output, re.M), name
    r = runner.invoke(app, ["templates", "peg_insertion"])
    assert r.exit_code == 0, r.output
    info = template_info("peg_insertion")
    for p in info.params.values():
        assert re.search(rf"^  {p.name} +{p.type} ", r.output, re.M), p.name
    assert "required" in r.output and 'default "compliant_insertion"' in r.output
    assert "the bore or slot to insert into" in r.output
    assert "template:\n    name: peg_insertion\n    params:" in r.output
    r = runner.invoke(app, ["templates", "peg_insertion", "--json"])
    data = json.loads(r.output)
    assert {p["name"] for p in data["params"]} == set(info.params)
    r = runner.invoke(app, ["templates", "peg_insert"])
    assert r.exit_code == 2 and "did you mean 'peg_insertion'?" in r.output


#: what a description of a profile may not carry: measurements, lab history, rule IDs
LAB_NOTE = re.compile(r"measured|randomised trials|\bmm measured|\(lint|CS1\d\d|\d+ ?N/m x")


@pytest.mark.parametrize("name", ["controller_profiles.yaml", "guard_profiles.yaml"])
def test_profile_descriptions_are_short_facts(name: str) -> None:
    data = yaml.safe_load((ROOT / "profiles" / name).read_text())
    for pid, prof in data.items():
        desc = " ".join(str(prof["description"]).split())
        assert len(desc) <= 400, (pid, len(desc))
        assert not LAB_NOTE.search(desc), (pid, desc)


def test_help_does_not_import_the_compiler() -> None:
    """Start-up: `costream --help` loads no pydantic, numpy, jinja2 or mujoco
    (benchmarks/bench_cli.py measures the time)."""
    code = (
        "import sys; sys.argv = ['costream', '--help']\n"
        "from costream_compiler.cli import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('pydantic', 'numpy', 'jinja2', 'mujoco', 'casadi') "
        "if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "HEAVY []" in r.stdout, r.stdout[-400:]
