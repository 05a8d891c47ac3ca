"""The project's own files install everything: every package folder is listed."""

import tomllib

from tests.conftest import REPO


def test_every_package_folder_is_listed_in_pyproject():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    dirs = cfg["package-dir"]
    found = set()
    for name, folder in dirs.items():
        root = REPO / folder
        for init in root.rglob("__init__.py"):
            rel = init.parent.relative_to(root)
            found.add(".".join([name, *rel.parts]) if rel.parts else name)
    found.add("costream_runtime.assets")  # a data-only package (the MJCF model)
    assert found == listed, f"missing from pyproject: {found - listed}; stale: {listed - found}"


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
