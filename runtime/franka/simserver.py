"""franka-sim (the libfranka protocol simulator) on loopback, in a private network namespace.

franka-sim serves the FCI on the fixed ports 1337 (arm) and 1338 (hand) and binds
0.0.0.0, so it runs in its own network namespace (``ip netns add``; root only), and so
must every client (``ip netns exec NS ...``, see :meth:`SimServer.prefix`). Its virtual
environment (``make franka-sim``: it pins numpy 1.26 and mujoco < 3.3) holds a meshless
FR3 model (:mod:`costream_runtime.franka.fr3_mjcf`) given as ``$FR3_MJCF``, so nothing is
downloaded at run time. Server and clients run under SCHED_FIFO (``chrt``) when allowed,
as libfranka's real-time mode would on a robot PC.

    with SimServer(Path(".cache/franka-sim")) as sim:
        subprocess.run([*sim.prefix(), "costream", "run", "plan.json", "--robot",
                        "127.0.0.1", "--realtime", "ignore"])

Used by the tests (``tests/franka``) and ``benchmarks/bench_robot_loop.py``. With
``shim=True`` (the default) the server runs through :mod:`costream_runtime.franka.fsim_shim`,
which adds what franka-sim lacks (an external push reported as libfranka reports it, an
injected collision reflex) on request through :attr:`SimServer.control`; without a
request it changes nothing.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: the drill bit's shank: franka-sim's kinematic hand closes on a virtual object this wide
DEFAULT_OBJECT_WIDTH_M = 0.008


def fifo_allowed() -> bool:
    return shutil.which("chrt") is not None and (
        subprocess.run(["chrt", "-f", "10", "true"], capture_output=True).returncode == 0
    )


def can_run() -> str | None:
    """None when a server can run here, else why not."""
    if sys.platform != "linux":
        return "franka-sim runs in a Linux network namespace"
    if os.geteuid() != 0:
        return "a network namespace needs root"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    return None


class SimServer:
    """Starts franka-sim in a fresh network namespace; stops it and deletes the namespace
    on exit (whatever happened)."""

    def __init__(
        self,
        fsim_dir: Path,
        object_width_m: float = DEFAULT_OBJECT_WIDTH_M,
        log: Path | None = None,
        extra_args: tuple[str, ...] = ("--enforce-comm-constraints", "--enforce-motion-limits"),
        shim: bool = True,
    ) -> None:
        self.fsim_dir = Path(fsim_dir)
        self.netns = f"costream-fsim-{os.getpid()}-{int(time.monotonic() * 1e3) % 100000}"
        self.fifo = fifo_allowed()
        self.log = log or Path(tempfile.mkstemp(prefix="franka-sim-", suffix=".log")[1])
        self.args = [*extra_args, "--gripper-object-width", str(object_width_m)]
        self.proc: subprocess.Popen | None = None
        self.shim = shim
        #: the shim's request file (JSON lines: {"push": [6]} / {"reflex": name})
        self.control = Path(tempfile.mkstemp(prefix="franka-sim-control-", suffix=".jsonl")[1])

    def prefix(self, prio: int = 45) -> list[str]:
        """The command prefix that runs a client beside the server."""
        p = ["ip", "netns", "exec", self.netns]
        return [*p, "chrt", "-f", str(prio)] if self.fifo else p

    def _port_open(self) -> bool:
        probe = (
            "import socket,sys; s=socket.socket(); s.settimeout(0.5); "
            "sys.exit(s.connect_ex(('127.0.0.1', 1337)))"
        )
        r = subprocess.run(["ip", "netns", "exec", self.netns, sys.executable, "-c", probe])
        return r.returncode == 0

    def __enter__(self) -> SimServer:
        why = can_run()
        if why:
            raise RuntimeError(why)
        server = self.fsim_dir / "bin" / "run-franka-sim-server"
        model = self.fsim_dir / "fr3_meshless.xml"
        if not server.exists() or not model.exists():
            raise RuntimeError(f"franka-sim is not installed in {self.fsim_dir}: make franka-sim")
        subprocess.run(["ip", "netns", "add", self.netns], check=True)
        try:
            subprocess.run(
                ["ip", "netns", "exec", self.netns, "ip", "link", "set", "lo", "up"], check=True
            )
            cmd = ["ip", "netns", "exec", self.netns]
            if self.fifo:
                cmd += ["chrt", "-f", "40"]
            if self.shim:
                shim = Path(__file__).with_name("fsim_shim.py")
                cmd += [str(self.fsim_dir / "bin" / "python"), str(shim), str(self.control), "--"]
                cmd += self.args
            else:
                cmd += [str(server), *self.args]
            env = os.environ | {"FR3_MJCF": str(model)}
            with open(self.log, "w") as fh:
                self.proc = subprocess.Popen(
                    cmd, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True, env=env
                )
            t_end = time.monotonic() + 60.0
            while not self._port_open():
                if self.proc.poll() is not None or time.monotonic() > t_end:
                    raise RuntimeError(f"franka-sim did not start:\n{self.log_text()[-3000:]}")
                time.sleep(0.3)
        except BaseException:
            self.__exit__()
            raise
        return self

    def request(self, **msg: Any) -> None:
        """Ask the shim for a push or a reflex now (see :mod:`fsim_shim`)."""
        import json

        with open(self.control, "a") as f:
            f.write(json.dumps(msg) + "\n")

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")

    def __exit__(self, *exc: Any) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)  # its own session: the server and its children
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=5)
        # anything still in the namespace (a client that outlived its test) goes too
        pids = subprocess.run(
            ["ip", "netns", "pids", self.netns], capture_output=True, text=True
        ).stdout.split()
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, ValueError):
                os.kill(int(pid), signal.SIGKILL)
        subprocess.run(["ip", "netns", "delete", self.netns], check=False)
