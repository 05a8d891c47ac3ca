"""Fixtures for the Franka backend: FR3 plans, and franka-sim (the libfranka protocol
simulator) serving on port 1337 inside a private network namespace.

The server's virtual environment is built once by ``make franka-sim`` (``make test`` does
it first; this fixture runs it too when it is missing) and cached under ``.cache/``. The
server binds 0.0.0.0, so it runs in its own network namespace (``ip netns``, root only) and
so does every client: the tests run ``costream run --robot 127.0.0.1`` (or the driver
``_driver.py``) through ``ip netns exec``. Both run under SCHED_FIFO (``chrt``) when the
machine allows it, as libfranka's real-time mode would on a robot PC: this machine is
shared and not real-time, and a client answer later than the simulator's next cycle is a
lost cycle.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from costream_runtime.franka.simserver import SimServer, can_run

REPO = Path(__file__).resolve().parents[2]


def pytest_collection_modifyitems(config, items):
    """Every test here carries the ``robot`` mark: ``make test-robot`` runs them (CI runs it
    after ``make test``, which leaves them out to stay within the suite's time budget)."""
    here = Path(__file__).parent
    for item in items:
        if Path(str(item.fspath)).is_relative_to(here):
            item.add_marker(pytest.mark.robot)


FSIM = REPO / ".cache" / "franka-sim"
DRIVER = Path(__file__).with_name("_driver.py")
#: the drill bit's shank is 8 mm: franka-sim's kinematic hand closes on a virtual object
OBJECT_WIDTH_M = 0.008


@dataclass
class FrankaSim:
    server: SimServer

    @property
    def netns(self) -> str:
        return self.server.netns

    def run(self, args: list[str], timeout: float = 240.0) -> subprocess.CompletedProcess:
        return subprocess.run(
            [*self.server.prefix(), *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=REPO,
        )

    def drive(self, *args: str, timeout: float = 240.0) -> dict:
        """Run ``_driver.py`` in the namespace; its last stdout line is a JSON summary."""
        r = self.run([sys.executable, str(DRIVER), *args], timeout=timeout)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
        assert lines, f"driver failed ({r.returncode}):\n{r.stdout}\n{r.stderr}"
        return json.loads(lines[-1]) | {
            "returncode": r.returncode,
            "stdout": r.stdout,
            "stderr": r.stderr,
        }

    def log_text(self) -> str:
        return self.server.log_text()


@pytest.fixture(scope="session")
def franka_sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FrankaSim]:
    why = can_run()
    if why:
        pytest.skip(f"franka-sim: {why}")
    if not (FSIM / ".installed").exists():  # `make test` builds it first; cached after
        subprocess.run(["make", "-s", "franka-sim"], cwd=REPO, check=True, timeout=1200)
    log = tmp_path_factory.mktemp("franka_sim") / "server.log"
    with SimServer(FSIM, OBJECT_WIDTH_M, log=log) as server:
        yield FrankaSim(server)


def _fr3_task(src: Path, dst: Path, stages: int | None = None) -> Path:
    """The drill task compiled for the FR3 (optionally only its first ``stages``), edited
    as text (a YAML round trip would turn the recovery rules' ``on:`` keys into True)."""
    shutil.copytree(src, dst)
    text = (dst / "task.yaml").read_text()
    text, n = re.subn(r"(?m)^platform: franka_panda$", "platform: franka_fr3", text)
    assert n == 1
    if stages is not None:
        starts = [m.start() for m in re.finditer(r"(?m)^  - name: ", text)]
        if stages < len(starts):
            text = text[: starts[stages]]
    (dst / "task.yaml").write_text(text)
    return dst / "task.yaml"


def _compile(task: Path) -> Path:
    from costream_compiler.compiler import compile_task
    from costream_compiler.plan import write_plan

    out = task.with_name("plan.json")
    write_plan(compile_task(task), out)
    return out


@pytest.fixture(scope="session")
def fr3_plans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``full``: the drill plan for the FR3; ``short``: its first two stages (pre_grasp in
    free space, the grasp's guarded descent and the hand's grasp); ``panda``: the drill
    plan as shipped (for the Panda)."""
    base = tmp_path_factory.mktemp("fr3_plans")
    src = REPO / "examples" / "drill_insertion"
    return {
        "full": _compile(_fr3_task(src, base / "full")),
        "short": _compile(_fr3_task(src, base / "short", stages=2)),
        "panda": _compile(_panda(src, base / "panda")),
    }


def _panda(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst / "task.yaml"
