"""The project's own files install everything: every package folder is listed, every data
file is package data, and the installed layout (no repository around) finds its data."""

import shutil
import tomllib
from pathlib import Path

import pytest

from tests.conftest import REPO

SETUPTOOLS = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


def _folder(package: str) -> Path:
    """The repository folder setuptools builds ``package`` from (longest package-dir match)."""
    dirs = SETUPTOOLS["package-dir"]
    parts = package.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in dirs:
            return REPO / dirs[".".join(parts[:n])] / Path(*parts[n:])
    return REPO / Path(*parts)


def _data_packages() -> dict[str, Path]:
    """Listed packages without an ``__init__.py``: data only, installed through package-data."""
    return {
        p: _folder(p) for p in SETUPTOOLS["packages"] if not (_folder(p) / "__init__.py").is_file()
    }


def _package_data_files() -> set[Path]:
    """Every file the package-data globs put into a wheel (globbed the way setuptools does)."""
    files = set()
    for package, globs in SETUPTOOLS["package-data"].items():
        for pattern in globs:
            files |= {f for f in _folder(package).glob(pattern) if f.is_file()}
    return files


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(SETUPTOOLS["packages"])
    found = set()
    for name, folder in SETUPTOOLS["package-dir"].items():
        root = REPO / folder
        for init in root.rglob("__init__.py"):
            rel = init.parent.relative_to(root)
            found.add(".".join([name, *rel.parts]) if rel.parts else name)
    # data-only packages (the MJCF model, profiles/, templates/, the prompt's example) have
    # no __init__.py; each must exist and ship files through package-data
    for name, folder in _data_packages().items():
        assert folder.is_dir(), f"{name}: {folder} does not exist"
        assert SETUPTOOLS["package-data"].get(name), f"data-only package {name} has no package-data"
        found.add(name)
    assert found == listed, f"missing from pyproject: {found - listed}; stale: {listed - found}"


def test_data_folders_are_mapped_as_in_the_lookup_helper():
    from costream_compiler.data import FOLDERS

    for name, folder in FOLDERS.items():
        assert SETUPTOOLS["package-dir"][f"costream_compiler.data.{name}"] == folder


@pytest.mark.parametrize("folder", ["profiles", "templates", "families"])
def test_package_data_covers_every_data_file(folder):
    shipped = _package_data_files()
    on_disk = {
        f for f in (REPO / folder).rglob("*") if f.is_file() and "__pycache__" not in f.parts
    }
    assert on_disk, folder
    missing = sorted(str(f.relative_to(REPO)) for f in on_disk - shipped)
    assert not missing, (
        f"not installed by a wheel (add to [tool.setuptools.package-data]): {missing}"
    )


def test_data_lookups_resolve_to_existing_files():
    from costream_compiler import profiles, prompt, templates

    assert (profiles.PROFILES_DIR / "controller_profiles.yaml").is_file()
    assert (profiles.PROFILES_DIR / "guard_profiles.yaml").is_file()
    assert profiles.calibration_path("franka_panda").is_file()
    assert {"peg_insertion", "pick_place"} <= set(templates.available_templates())
    assert (templates.TEMPLATES_DIR / prompt.PROMPT_TEMPLATE).is_file()
    example = {prompt.EXAMPLE_DIR / "task.yaml", prompt.EXAMPLE_DIR / "scene.yaml"}
    assert all(f.is_file() for f in example)
    assert example <= _package_data_files(), "the prompt's example is not package data"


def _installed_copy(site: Path) -> None:
    """``costream_compiler`` laid out as a wheel installs it: modules plus package-data."""
    data = SETUPTOOLS["package-data"]
    for package in SETUPTOOLS["packages"]:
        if not package.startswith("costream_compiler"):
            continue
        src, dst = _folder(package), site / Path(*package.split("."))
        dst.mkdir(parents=True, exist_ok=True)
        for f in src.glob("*.py"):
            shutil.copy2(f, dst / f.name)
        for pattern in data.get(package, []):
            for f in src.glob(pattern):
                (dst / f.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, dst / f.relative_to(src))


def test_installed_layout_finds_its_data_without_the_repository(tmp_path):
    """Compile, list profiles and build a prompt from a wheel-like copy, run elsewhere."""
    import os
    import subprocess
    import sys

    from costream_compiler.compiler import compile_task
    from costream_compiler.plan import write_plan
    from costream_compiler.prompt import _strip_comments

    site = tmp_path / "site"
    _installed_copy(site)
    code = (
        "import costream_compiler.data as d, costream_compiler.profiles as p, "
        "costream_compiler.templates as t, costream_compiler.prompt as pr; "
        "print(d.__file__); print(p.PROFILES_DIR); print(t.TEMPLATES_DIR); print(pr.EXAMPLE_DIR)"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}

    def run(*args: str) -> str:
        out = subprocess.run(
            [sys.executable, *args], capture_output=True, text=True, cwd=tmp_path, env=env
        )
        assert out.returncode == 0, out.stderr
        return out.stdout

    located = [Path(line) for line in run("-c", code).split()]
    assert all(p.is_relative_to(site) for p in located), located

    # the console script's entry point (``python -m costream_compiler.cli`` lacks ``prompt``)
    cli = ["-c", "from costream_compiler.cli import main; main()"]
    assert "compliant_insertion" in run(*cli, "profiles", "--platform", "franka_panda")
    for example in ("drill_insertion", "templated_peg_insertion"):
        task = REPO / "examples" / example / "task.yaml"
        run(*cli, "compile", str(task), "-o", str(tmp_path / f"{example}.json"))
        write_plan(compile_task(task), tmp_path / f"{example}.here.json")
        installed = (tmp_path / f"{example}.json").read_bytes()
        assert installed == (tmp_path / f"{example}.here.json").read_bytes(), example
    scene = REPO / "examples" / "drill_insertion" / "scene.yaml"
    text = run(*cli, "prompt", "--scene", str(scene), "insert the bit")
    example_task = (REPO / "examples" / "drill_insertion" / "task.yaml").read_text()
    assert _strip_comments(example_task) in text


def test_runtime_is_not_installed_as_top_level_runtime(tmp_path):
    import subprocess
    import sys

    code = (
        "import importlib.util as u; "
        "print(u.find_spec('costream_runtime') is not None, u.find_spec('runtime') is None)"
    )
    # from another folder, so the repository root is not on sys.path
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path
    )
    assert out.stdout.split() == ["True", "True"]


def test_compiler_does_not_import_mujoco():
    import subprocess
    import sys

    code = (
        "import sys; from costream_compiler.compiler import compile_task; "
        f"compile_task({str(REPO / 'examples/drill_insertion/task.yaml')!r}); "
        "print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_python_dash_m_runs_the_whole_cli() -> None:
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "costream_compiler", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for command in ("compile", "run", "lint", "prompt", "eval"):
        assert command in out, command


def test_the_runtime_never_imports_the_compiler() -> None:
    """The runtime depends on the plan contract (costream_plan) only; the compiler is an
    optional neighbour (tests/runtime/test_envelope.py runs a plan with it unimportable)."""
    import re

    offenders = []
    for f in sorted((REPO / "runtime").rglob("*.py")):
        for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            if re.match(r"\s*(from|import)\s+costream_compiler\b", line):
                offenders.append(f"{f.relative_to(REPO)}:{n}: {line.strip()}")
    assert not offenders, "\n".join(offenders)
