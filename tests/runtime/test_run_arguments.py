"""`costream run` / `report` arguments refused before any simulation, and the exit-3 net.

No case here simulates: each must fail in well under a second of work with exit 2 and a
message naming the option, the valid choices or the file.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.compiler import compile_task
from costream_compiler.plan import write_plan
from tests.conftest import EXAMPLES

runner = CliRunner()


@pytest.fixture(scope="module")
def plan_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("plan") / "plan.json"
    write_plan(compile_task(EXAMPLES / "drill_insertion" / "task.yaml"), p)
    return p


def run_refused(plan_path: Path, *args: str) -> str:
    t0 = time.perf_counter()
    r = runner.invoke(app, ["run", str(plan_path), "--sim", "--quiet", *args])
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    assert "running" not in r.output and "SUCCESS" not in r.output  # no simulation started
    assert time.perf_counter() - t0 < 20
    return r.output


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["--displace", "spoon:0.01,0,0"], ["no object 'spoon'", "fixture", "drill_bit"]),
        (["--displace", "fixture:nan,0,0"], ["not a finite"]),
        (["--displace", "fixture:1e999,0,0"], ["not a finite"]),
        (["--displace", "fixture:3,0,0"], ["more than the 0.1 m"]),
        (["--displace", "fixture:1,2"], ["expected OBJECT:dx,dy,dz"]),
        (["--seed", "-1"], ["--seed"]),
    ],
)
def test_bad_run_arguments(plan_path: Path, args: list[str], fragments: list[str]) -> None:
    out = run_refused(plan_path, *args)
    for f in fragments:
        assert f in out, (f, out)


def test_out_must_be_a_writable_folder(plan_path: Path, tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    assert "is a regular file" in run_refused(plan_path, "--out", str(tmp_path / "file"))
    assert "is inside" in run_refused(plan_path, "--out", str(tmp_path / "file" / "run"))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    assert "not writable" in run_refused(plan_path, "--out", str(ro / "run"))
    assert (tmp_path / "file").read_text() == "x" and list(ro.iterdir()) == []


def _fake_run(d: Path, n: int = 5) -> None:
    d.mkdir(parents=True, exist_ok=True)
    cols = {"t_s": (n,), "wrench": (n, 6), "p_cmd": (n, 3), "p_meas": (n, 3), "rot_err": (n, 3)}
    np.savez_compressed(d / "log.npz", **{k: np.zeros(s) for k, s in cols.items()})
    (d / "events.json").write_text(json.dumps([{"kind": "stage_start", "t_s": 0, "stage": "a"}]))


def _report(d: Path) -> Any:
    return runner.invoke(app, ["report", str(d)])


def test_report_accepts_a_minimal_run_folder(tmp_path: Path) -> None:
    _fake_run(tmp_path / "run")
    r = _report(tmp_path / "run")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "run" / "force.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [
        ("not-a-run", "not a run folder"),
        ("truncated-log", "truncated or corrupt"),
        ("garbage-log", "truncated or corrupt"),
        ("missing-column", "lacks wrench"),
        ("bad-shape", "shape"),
        ("corrupt-events", "not valid JSON"),
        ("wrong-events", "expected a list of events"),
        ("missing-events", "event list not found"),
        ("fifo-log", "named pipe"),
        ("a-file", "is not a folder"),
    ],
)
def test_report_refuses_damaged_run_folders(tmp_path: Path, damage: str, fragment: str) -> None:
    d = tmp_path / "run"
    _fake_run(d)
    log, events = d / "log.npz", d / "events.json"
    if damage == "not-a-run":
        log.unlink()
        events.unlink()
    elif damage == "truncated-log":
        log.write_bytes(log.read_bytes()[: len(log.read_bytes()) // 2])
    elif damage == "garbage-log":
        log.write_bytes(b"PK\x03\x04" + os.urandom(200))
    elif damage == "missing-column":
        np.savez_compressed(log, t_s=np.zeros(5))
    elif damage == "bad-shape":
        np.savez_compressed(
            log, t_s=np.zeros(5), wrench=np.zeros((4, 6)), p_cmd=np.zeros((5, 3)),
            p_meas=np.zeros((5, 3)), rot_err=np.zeros((5, 3)),
        )  # fmt: skip
    elif damage == "corrupt-events":
        events.write_text('[{"kind": "stage_start", "t_s"')
    elif damage == "wrong-events":
        events.write_text('{"kind": 1}')
    elif damage == "missing-events":
        events.unlink()
    elif damage == "fifo-log":
        log.unlink()
        os.mkfifo(log)
    elif damage == "a-file":
        d = log
    r = _report(d)
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    assert fragment in r.output, r.output


def test_internal_error_is_one_line_and_exit_3(tmp_path: Path, plan_path: Path) -> None:
    """An injected bug (a function that raises) reaches main(): one line, exit 3."""
    code = (
        "import sys\n"
        "import costream_compiler.loader as c\n"
        "def broken(path):\n"
        "    raise KeyError('stages')\n"
        "c.load_task = broken\n"
        "from costream_compiler.cli import main\n"
        f"sys.argv = ['costream', 'compile', {str(plan_path)!r}, '-o', 'x.json']\n"
        "main()\n"
    )
    env = {**os.environ, "COSTREAM_DEBUG": ""}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env
    )
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "internal error in `costream compile`: KeyError" in lines[0]
    assert "COSTREAM_DEBUG=1" in lines[0] and "in broken" in lines[0]
    assert not (tmp_path / "x.json").exists()
    env["COSTREAM_DEBUG"] = "1"
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env
    )
    assert r.returncode == 3 and "Traceback" in r.stderr
