"""safe_io and the CLI on special files and odd output paths, through real subprocesses.

Each case must end quickly with exit 2 and a message naming the path, never hang (a FIFO
with no writer, /dev/zero), replace a device node or symlink, or leave a partial file.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from costream_plan.safe_io import (
    SafeIOError,
    check_output_folder,
    read_text_file,
    write_text_atomic,
)

COSTREAM = [sys.executable, "-m", "costream_compiler"]
TIMEOUT_S = 30


def costream(*args: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*COSTREAM, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        cwd=cwd,
        env={**os.environ, "COSTREAM_DEBUG": ""},
    )


def assert_refused(r: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr + r.stdout
    for f in fragments:
        assert f in r.stderr + r.stdout, (f, r.stderr)


# --- reading ------------------------------------------------------------------------------


def test_read_refuses_special_files_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for path, kind in ((fifo, "named pipe"), (tmp_path, "directory"), ("/dev/zero", "device")):
        with pytest.raises(SafeIOError, match=kind) as e:
            read_text_file(path, what="task file", max_bytes=1000)
        assert e.value.code == "not-regular"


def test_read_caps_size_while_reading_and_locates_bad_bytes(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    big.write_text("a" * 2001)
    with pytest.raises(SafeIOError, match="over the 2000-byte limit"):
        read_text_file(big, what="task file", max_bytes=2000)
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"a: 1\nb: \xc3\xa9\xff\n")  # an invalid byte after "b: é"
    with pytest.raises(SafeIOError) as e:
        read_text_file(bad, what="task file", max_bytes=2000)
    assert (e.value.line, e.value.column) == (2, 5) and "not UTF-8" in e.value.message
    with pytest.raises(SafeIOError, match="NUL byte"):
        read_text_file(tmp_path / "a\x00b", what="task file", max_bytes=10)


@pytest.mark.parametrize("target", ["/dev/zero", "fifo", "dir"])
def test_compile_refuses_special_task_files(tmp_path: Path, target: str) -> None:
    if target == "fifo":
        os.mkfifo(tmp_path / "fifo")
    if target == "dir":
        (tmp_path / "dir").mkdir()
    path = target if target.startswith("/") else tmp_path / target
    r = costream("compile", path, "-o", tmp_path / "plan.json")
    assert_refused(r, "expected a regular file")
    assert not (tmp_path / "plan.json").exists()


def test_scene_fifo_refused(drill_dir: Path) -> None:
    (drill_dir / "scene.yaml").unlink()
    os.mkfifo(drill_dir / "scene.yaml")
    r = costream("compile", drill_dir / "task.yaml", "-o", drill_dir / "plan.json")
    assert_refused(r, "scene.yaml", "named pipe")


def test_prompt_scene_special_files_refused(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from costream_compiler.cli import app

    os.mkfifo(tmp_path / "fifo")
    assert_refused(costream("prompt", "--scene", tmp_path / "fifo", "insert it"), "named pipe")
    for scene in ("/dev/zero", tmp_path):  # in-process: these cannot hang the test
        r = CliRunner().invoke(app, ["prompt", "--scene", str(scene), "insert it"])
        assert r.exit_code == 2 and "regular file" in r.output, r.output


def test_lint_fifo_is_unreadable_not_a_hang(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "task.yaml")
    r = costream("lint", tmp_path / "task.yaml", "--format", "github")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "named pipe" in r.stdout + r.stderr


# --- writing ------------------------------------------------------------------------------


def test_write_atomic_replaces_regular_files_keeping_their_mode(tmp_path: Path) -> None:
    f = tmp_path / "out.json"
    f.write_text("old")
    f.chmod(0o640)
    write_text_atomic(f, "new")
    assert f.read_text() == "new" and stat.S_IMODE(f.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]  # no temp file left


@pytest.mark.parametrize("case", ["dir", "missing-folder", "fifo", "symlink", "read-only-dir"])
def test_compile_output_refused(drill_dir: Path, tmp_path: Path, case: str) -> None:
    target = tmp_path / "target"
    if case == "dir":
        target.mkdir()
        out, frag = target, "is a directory"
    elif case == "missing-folder":
        out, frag = tmp_path / "nope" / "plan.json", "does not exist"
    elif case == "fifo":  # stands in for a device node such as /dev/null
        os.mkfifo(target)
        out, frag = target, "named pipe"
    elif case == "symlink":
        real = tmp_path / "real.json"
        real.write_text("keep\n")
        target.symlink_to(real)
        out, frag = target, "symbolic link"
    else:
        target.mkdir()
        target.chmod(0o555)
        out, frag = target / "plan.json", "not writable"
    r = costream("compile", drill_dir / "task.yaml", "-o", out)
    assert_refused(r, frag)
    if case == "symlink":
        assert target.is_symlink() and (tmp_path / "real.json").read_text() == "keep\n"
    if case == "fifo":
        assert stat.S_ISFIFO(os.lstat(target).st_mode)
    if case == "read-only-dir":
        assert list(target.iterdir()) == []


def test_dev_null_is_not_replaced(drill_dir: Path) -> None:
    r = costream("compile", drill_dir / "task.yaml", "-o", "/dev/null")
    assert_refused(r, "character device")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_prompt_and_schema_outputs_refused(tmp_path: Path, drill_dir: Path) -> None:
    (tmp_path / "d").mkdir()
    assert_refused(
        costream("prompt", "--scene", drill_dir / "scene.yaml", "x", "-o", tmp_path / "d"),
        "is a directory",
    )
    (tmp_path / "file").write_text("x")
    assert_refused(costream("schema", "all", "--out-dir", tmp_path / "file"), "file")
    assert (tmp_path / "file").read_text() == "x"


def test_output_folder_checks(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    check_output_folder(tmp_path / "new" / "deeper")  # missing folders are created later
    with pytest.raises(SafeIOError, match="is a regular file"):
        check_output_folder(tmp_path / "f")
    with pytest.raises(SafeIOError, match="is inside"):
        check_output_folder(tmp_path / "f" / "sub")


def test_plan_commands_refuse_special_files(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "plan.json")
    for command, plan in (
        ("verify", tmp_path / "plan.json"),
        ("verify", "/dev/zero"),
        ("explain", tmp_path / "plan.json"),
        ("explain", tmp_path),
    ):
        assert_refused(costream(command, plan), "expected a regular file as the plan file")


def test_outputs_never_overwrite_their_inputs(drill_dir: Path) -> None:
    from typer.testing import CliRunner

    from costream_compiler.cli import app

    before = {f: f.read_bytes() for f in (drill_dir / "task.yaml", drill_dir / "scene.yaml")}
    runner = CliRunner()
    for out in before:
        r = runner.invoke(app, ["compile", str(drill_dir / "task.yaml"), "-o", str(out)])
        assert r.exit_code == 2 and "refusing to overwrite" in r.output, r.output
    scene = drill_dir / "scene.yaml"
    r = runner.invoke(app, ["prompt", "--scene", str(scene), "x", "-o", str(scene)])
    assert r.exit_code == 2 and "refusing to overwrite" in r.output, r.output
    assert {f: f.read_bytes() for f in before} == before
