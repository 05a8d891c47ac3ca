import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "examples"


@pytest.fixture
def drill_dir(tmp_path: Path) -> Path:
    """A writable copy of examples/drill_insertion."""
    d = tmp_path / "drill"
    shutil.copytree(EXAMPLES / "drill_insertion", d)
    for f in d.glob("plan*.json"):
        f.unlink()
    return d
