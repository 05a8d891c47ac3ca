"""Where the package finds its data files: one lookup for every module.

The data lives in top-level folders of the repository (``profiles/``, ``templates/``,
``examples/``, ``families/``). pyproject.toml maps each into the package as a data-only package
``costream_compiler.data.<name>`` (``[tool.setuptools] package-dir`` and
``package-data``), so a wheel installs the files beside this module, e.g.
``site-packages/costream_compiler/data/profiles/platforms/franka_panda.yaml``, and
:func:`data_dir` finds them with :mod:`importlib.resources`.

An editable install (``pip install -e .``) or a plain checkout copies nothing: setuptools'
editable finder cannot import a data-only package mapped outside its parent's folder, so
there the files are read from the repository folder the package is built from.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

#: data package ``costream_compiler.data.<name>`` -> the repository folder it is built from
#: (must match ``package-dir`` in pyproject.toml; tests/test_packaging.py checks it).
FOLDERS: dict[str, str] = {
    "profiles": "profiles",
    "templates": "templates",
    "examples": "examples",
    "families": "families",
}


def data_dir(name: str) -> Path:
    """The folder holding the data package ``costream_compiler.data.<name>``."""
    installed = Path(str(files(__name__) / name))
    if installed.is_dir():
        return installed
    checkout = Path(__file__).resolve().parent.parent.parent / FOLDERS[name]
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(
        f"costream data folder '{name}' not found (looked in {installed} and {checkout}); "
        "the installation is incomplete, reinstall costream"
    )
