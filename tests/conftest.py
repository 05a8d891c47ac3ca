import os
import shutil
from pathlib import Path

import pytest

# offscreen rendering (the --video tests) without a display: EGL, chosen before mujoco loads
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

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
