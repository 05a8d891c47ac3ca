"""``costream eval --ray``: the same trial records as a local run, on a fresh local Ray
instance (``auto``) and on a Ray head started on loopback; bad addresses exit 2 before any
trial runs.

The Ray sweeps run ``costream eval`` in a child process (its own process group, killed when
it overruns), and the head is ``ray start --head --block`` in its own process group, stopped
in a ``finally`` by signalling that group only: ``ray stop`` would end every Ray process on
the machine, other people's included. Every wait is bounded.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.evaluation import ray_backend

EXAMPLES = Path(__file__).parents[2] / "examples"
TRIALS = "2"
runner = CliRunner()
needs_ray = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None,
    reason="ray is not installed: pip install costream[ray] (or .[dev]) to run the Ray tests",
)
#: what the driver and `ray start` need on this machine (no telemetry, no token, loopback)
RAY_ENV = {
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_AUTH_MODE": "disabled",
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
}
#: wall-clock fields, the only ones allowed to differ between runs
WALL_FIELDS = {"wall_s"}


def _env() -> dict[str, str]:
    env = dict(os.environ) | RAY_ENV
    env.setdefault("MUJOCO_GL", "egl")
    env["OMP_NUM_THREADS"] = "1"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _records(out: Path) -> dict[tuple, dict]:
    recs = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    return {
        (r["task"], r["condition"], r["seed"]): {k: v for k, v in r.items() if k not in WALL_FIELDS}
        for r in recs
    }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run_bounded(cmd: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    """Run ``cmd`` in its own process group; on overrun kill that group and fail."""
    p = subprocess.Popen(
        cmd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        out, _ = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, _ = p.communicate(timeout=30)
        pytest.fail(f"{' '.join(cmd)} overran {timeout_s} s:\n{out[-3000:]}")
    return subprocess.CompletedProcess(cmd, p.returncode, out, "")


def _eval_cmd(tasks: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "costream_compiler", "eval", str(tasks), "--trials", TRIALS,
            "--conditions", "full", "--out", str(out), *extra]  # fmt: skip


def _processes_mentioning(text: str) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if text in (d / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


def _stop_head(head: subprocess.Popen) -> None:
    """Stop this head alone: SIGTERM to ``ray start --block`` (it then stops the processes it
    started), SIGKILL to its process group if it overruns."""
    if head.poll() is None:
        head.terminate()
        try:
            head.wait(timeout=30)
            return
        except subprocess.TimeoutExpired:
            pass
    with contextlib.suppress(ProcessLookupError):
        os.killpg(head.pid, signal.SIGKILL)
    head.wait(timeout=10)


@pytest.fixture(scope="module")
def tasks(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("ray_tasks")
    shutil.copytree(EXAMPLES / "press_button", d / "press_button")  # the shortest task
    return d


@pytest.fixture(scope="module")
def local_records(tasks, tmp_path_factory) -> dict[tuple, dict]:
    """The reference: the same sweep in this process, --jobs 1."""
    out = tmp_path_factory.mktemp("local") / "ev"
    res = runner.invoke(
        app, ["eval", str(tasks), "--trials", TRIALS, "--conditions", "full", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    recs = _records(out)
    assert len(recs) == int(TRIALS)
    return recs


@needs_ray
@pytest.mark.slow
def test_ray_auto_gives_the_records_of_a_local_run(tasks, local_records, tmp_path):
    before = set(Path("/tmp").glob("costream-ray-*"))
    out = tmp_path / "ray_auto"
    res = _run_bounded(_eval_cmd(tasks, out, "--ray", "auto", "--jobs", "2"), timeout_s=150)
    assert res.returncode == 0, res.stdout
    assert "ray: a local Ray instance, 2 CPUs" in res.stdout
    assert _records(out) == local_records
    assert (out / "table.md").read_text().startswith("| task | full |")
    assert set(Path("/tmp").glob("costream-ray-*")) == before  # its temporary folder went


@needs_ray
@pytest.mark.slow
def test_ray_cluster_on_loopback_gives_the_records_of_a_local_run(tasks, local_records, tmp_path):
    port = _free_port()
    temp_dir = tempfile.mkdtemp(prefix="cs-rayhead-", dir="/tmp")  # short: Ray's socket paths
    log_path = tmp_path / "head.log"
    ray_cli = Path(sys.executable).with_name("ray")
    ray_cmd = [str(ray_cli)] if ray_cli.exists() else [sys.executable, "-m", "ray.scripts.scripts"]
    with log_path.open("w") as log:
        head = subprocess.Popen(
            [*ray_cmd, "start", "--head", f"--port={port}", "--num-cpus=1",
             "--node-ip-address=127.0.0.1", "--include-dashboard=false",
             f"--temp-dir={temp_dir}", "--disable-usage-stats", "--block"],
            env=_env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        while "Ray runtime started" not in log_path.read_text():
            if head.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"the Ray head did not start:\n{log_path.read_text()[-3000:]}")
            time.sleep(0.5)
        out = tmp_path / "ray_cluster"
        res = _run_bounded(_eval_cmd(tasks, out, "--ray", f"127.0.0.1:{port}"), timeout_s=150)
        assert res.returncode == 0, res.stdout
        assert f"ray: the Ray cluster at 127.0.0.1:{port}, 1 CPU" in res.stdout
        assert _records(out) == local_records
    finally:
        _stop_head(head)
        deadline = time.monotonic() + 20
        while (left := _processes_mentioning(temp_dir)) and time.monotonic() < deadline:
            time.sleep(0.5)
        shutil.rmtree(temp_dir, ignore_errors=True)
    assert not left, f"Ray processes of the head still running: {left}"


@pytest.mark.parametrize(
    "address", ["not-an-address", "127.0.0.1", "127.0.0.1:0", "127.0.0.1:99999", ":6379", "auto:1"]
)
def test_a_malformed_ray_address_exits_2_before_any_trial(tmp_path, address):
    out = tmp_path / "ev"
    res = runner.invoke(app, ["eval", str(EXAMPLES), "--ray", address, "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "auto" in res.output and "HOST:PORT" in res.output
    assert not out.exists()


@needs_ray
def test_a_ray_address_where_nothing_listens_exits_2_before_any_trial(tmp_path):
    out = tmp_path / "ev"
    port = _free_port()  # closed again: nothing listens there
    t0 = time.monotonic()
    res = runner.invoke(
        app, ["eval", str(EXAMPLES), "--ray", f"127.0.0.1:{port}", "--out", str(out)]
    )
    assert res.exit_code == 2, res.output
    assert f"no Ray head reachable at 127.0.0.1:{port}" in res.output
    assert "valid forms: auto" in res.output and "HOST:PORT" in res.output
    assert not out.exists() and time.monotonic() - t0 < 30


@needs_ray
@pytest.mark.slow
def test_a_ray_address_where_something_else_listens_exits_2_within_bounds(tmp_path):
    """A TCP listener that is not a Ray head: ``ray.init`` would retry for many minutes;
    here it makes one bounded attempt."""
    out = tmp_path / "ev"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        t0 = time.monotonic()
        res = _run_bounded(
            [sys.executable, "-m", "costream_compiler", "eval", str(EXAMPLES), "--ray",
             f"127.0.0.1:{port}", "--out", str(out)],
            timeout_s=90,
        )  # fmt: skip
        took = time.monotonic() - t0
    assert res.returncode == 2, res.stdout
    assert "could not join a Ray cluster there" in res.stdout and "valid forms: auto" in res.stdout
    assert not out.exists() and took < 60


def test_without_ray_installed_the_error_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setattr(ray_backend, "ray_installed", lambda: False)
    out = tmp_path / "ev"
    res = runner.invoke(app, ["eval", str(EXAMPLES), "--ray", "auto", "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "pip install costream[ray]" in res.output
    assert not out.exists()
