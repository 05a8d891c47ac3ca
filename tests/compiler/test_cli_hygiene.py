"""CLI hygiene: --version, option choices as enums (listed in --help, bad values exit 2),
clean usage lines, and `compile` without -o writing outside the task's source folder."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler import __version__
from costream_compiler.cli import SchemaName, app, default_plan_path

runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]
COMMANDS = [
    "compile",
    "verify",
    "keygen",
    "schema",
    "profiles",
    "explain",
    "run",
    "eval",
    "report",
    "lint",
    "prompt",
]


def test_version() -> None:
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.output == f"costream {__version__}\n"
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert pyproject["project"]["version"] == __version__


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_has_clean_usage_and_untyped_flags(command: str | None) -> None:
    r = runner.invoke(app, [command, "--help"] if command else ["--help"])
    assert r.exit_code == 0, r.output
    usage = next(ln for ln in r.output.splitlines() if "Usage:" in ln).strip()
    assert "{" not in usage and "}" not in usage, usage
    assert "<bool>" not in r.output
    assert re.search(r"--help\s+Show this message", r.output)


def test_usage_lines_name_arguments_in_capitals() -> None:
    def usage(*args: str) -> str:
        out = runner.invoke(app, [*args, "--help"]).output
        return next(ln for ln in out.splitlines() if "Usage:" in ln).strip()

    assert usage("compile") == "Usage: costream compile [OPTIONS] TASK"
    assert usage("lint") == "Usage: costream lint [OPTIONS] [PATHS]..."
    # optional: --family draws the tasks instead
    assert usage("eval") == "Usage: costream eval [OPTIONS] [PATHS]..."
    assert usage("schema") == "Usage: costream schema [OPTIONS] [NAME]"


@pytest.mark.parametrize(
    ("args", "choices"),
    [
        (["compile", "--help"], "<text|json>"),
        (["lint", "--help"], "<text|concise|json|github|sarif>"),
        (["schema", "--help"], "<task|scene|stage|plan|all>"),
    ],
)
def test_help_lists_the_choices(args: list[str], choices: str) -> None:
    assert choices in runner.invoke(app, args, env={"COLUMNS": "160"}).output


def test_schema_names_match_the_schemas() -> None:
    from costream_compiler.json_schemas import SCHEMAS

    assert [n.value for n in SchemaName] == [*SCHEMAS, "all"]


@pytest.mark.parametrize(
    "args",
    [
        ["compile", "TASK", "--format", "yaml"],
        ["lint", "examples", "--format", "xml"],
        ["schema", "bogus"],
    ],
)
def test_a_bad_choice_exits_2_before_any_work(args: list[str], drill_dir: Path) -> None:
    args = [str(drill_dir / "task.yaml") if a == "TASK" else a for a in args]
    r = runner.invoke(app, [*args, "-o", str(drill_dir / "p.json")] if "compile" in args else args)
    assert r.exit_code == 2, r.output
    assert "Invalid value" in r.output and "is not one of" in r.output
    assert not (drill_dir / "p.json").exists()


def test_default_plan_path_is_named_after_the_task() -> None:
    assert default_plan_path(Path("examples/drill_insertion/task.yaml")) == Path(
        "runs/drill_insertion.plan.json"
    )
    assert default_plan_path(Path("specs/gpu.task.yaml")) == Path("runs/gpu.plan.json")


def test_compile_without_output_writes_runs_not_the_source_folder(
    drill_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    before = sorted(p.name for p in drill_dir.iterdir())
    r = runner.invoke(app, ["compile", str(drill_dir / "task.yaml")])
    assert r.exit_code == 0, r.output
    assert (work / "runs" / "drill.plan.json").is_file()
    assert "-> runs/drill.plan.json" in r.output
    assert sorted(p.name for p in drill_dir.iterdir()) == before  # nothing beside the sources


def test_a_failed_compile_without_output_creates_no_runs_folder(
    drill_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    t = drill_dir / "task.yaml"
    t.write_text(t.read_text().replace("kind: lift", "kind: hoist"))
    r = runner.invoke(app, ["compile", str(t)])
    assert r.exit_code == 2 and not (tmp_path / "runs").exists()
    (tmp_path / "runs").write_text("a file, not a folder\n")
    t.write_text(t.read_text().replace("kind: hoist", "kind: lift"))
    r = runner.invoke(app, ["compile", str(t)])
    assert r.exit_code == 2 and "runs" in r.output
