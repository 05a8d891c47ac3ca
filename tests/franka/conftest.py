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
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
FSIM = REPO / ".cache" / "franka-sim"
DRIVER = Path(__file__).with_name("_driver.py")
#: the drill bit's shank is 8 mm: franka-sim's kinematic hand closes on a virtual object
OBJECT_WIDTH_M = 0.008


def _fifo_ok() -> bool:
    return shutil.which("chrt") is not None and (
        subprocess.run(["chrt", "-f", "10", "true"], capture_output=True).returncode == 0
    )


@dataclass
class FrankaSim:
    netns: str
    log: Path
    fifo: bool

    def prefix(self, prio: int = 45) -> list[str]:
        """The command prefix that runs a client beside the server."""
        p = ["ip", "netns", "exec", self.netns]
        return [*p, "chrt", "-f", str(prio)] if self.fifo else p

    def run(self, args: list[str], timeout: float = 240.0) -> subprocess.CompletedProcess:
        return subprocess.run(
            [*self.prefix(), *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
        )

    def drive(self, *args: str, timeout: float = 240.0) -> dict:
        """Run ``_driver.py`` in the namespace; its last stdout line is a JSON summary."""
        r = self.run([sys.executable, str(DRIVER), *args], timeout=timeout)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
        assert lines, f"driver failed ({r.returncode}):\n{r.stdout}\n{r.stderr}"
        return json.loads(lines[-1]) | {"returncode": r.returncode, "stdout": r.stdout}

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")


def _build_venv() -> None:
    if not (FSIM / ".installed").exists():
        subprocess.run(["make", "-s", "franka-sim"], cwd=REPO, check=True, timeout=1200)


def _port_open(netns: str) -> bool:
    probe = (
        "import socket,sys; s=socket.socket(); s.settimeout(0.5); "
        "sys.exit(s.connect_ex(('127.0.0.1', 1337)))"
    )
    r = subprocess.run(["ip", "netns", "exec", netns, sys.executable, "-c", probe])
    return r.returncode == 0


@pytest.fixture(scope="session")
def franka_sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FrankaSim]:
    if sys.platform != "linux" or os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("franka-sim runs in a private network namespace: needs Linux, root, `ip`")
    _build_venv()
    netns = f"costream-fsim-{os.getpid()}"
    subprocess.run(["ip", "netns", "add", netns], check=True)
    subprocess.run(["ip", "netns", "exec", netns, "ip", "link", "set", "lo", "up"], check=True)
    fifo = _fifo_ok()
    log = tmp_path_factory.mktemp("franka_sim") / "server.log"
    env = os.environ | {"FR3_MJCF": str(FSIM / "fr3_meshless.xml"), "MUJOCO_GL": "egl"}
    cmd = ["ip", "netns", "exec", netns]
    if fifo:
        cmd += ["chrt", "-f", "40"]
    cmd += [
        str(FSIM / "bin" / "run-franka-sim-server"),
        "--enforce-comm-constraints",
        "--enforce-motion-limits",
        "--gripper-object-width",
        str(OBJECT_WIDTH_M),
    ]
    with open(log, "w") as fh:
        proc = subprocess.Popen(
            cmd, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True, env=env
        )
    try:
        t_end = time.monotonic() + 60.0
        while not _port_open(netns):
            if proc.poll() is not None or time.monotonic() > t_end:
                raise RuntimeError(f"franka-sim did not start:\n{log.read_text()[-3000:]}")
            time.sleep(0.3)
        yield FrankaSim(netns, log, fifo)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
        subprocess.run(["ip", "netns", "delete", netns], check=False)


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
