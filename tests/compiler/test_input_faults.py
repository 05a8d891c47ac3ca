"""Input faults of issue #35 are exit 2 with a located message, never exit 3: a symlink loop
as the scene or a mesh path, a scene path that is a FIFO or a folder (located at the task
file's `scene:` line), a plan path that loops."""

from __future__ import annotations

import os
from pathlib import Path

from typer.testing import CliRunner

from costream_compiler.cli import app
from tests.compiler.test_cli_bad_input import compile_expect_error, edit

runner = CliRunner()


def test_a_scene_path_in_a_symlink_loop(drill_dir: Path) -> None:
    (drill_dir / "scene.yaml").unlink()
    (drill_dir / "scene.yaml").symlink_to("loop.yaml")
    (drill_dir / "loop.yaml").symlink_to("scene.yaml")
    text = compile_expect_error(drill_dir / "task.yaml", "symbolic link loop")
    assert "task.yaml:7:8: scene:" in text, text


def test_a_scene_path_that_is_a_fifo_or_a_folder(drill_dir: Path) -> None:
    (drill_dir / "scene.yaml").unlink()
    os.mkfifo(drill_dir / "scene.yaml")
    text = compile_expect_error(drill_dir / "task.yaml", "is a named pipe (FIFO)")
    assert "task.yaml:7:8: scene:" in text, text
    (drill_dir / "scene.yaml").unlink()
    (drill_dir / "scene.yaml").mkdir()
    text = compile_expect_error(drill_dir / "task.yaml", "is a directory")
    assert "task.yaml:7:8: scene:" in text, text


def test_a_mesh_path_in_a_symlink_loop(drill_dir: Path) -> None:
    (drill_dir / "a.obj").symlink_to("b.obj")
    (drill_dir / "b.obj").symlink_to("a.obj")
    edit(
        drill_dir / "scene.yaml",
        "geometry: {type: cylinder, radius: 0.004, height: 0.07}",
        "geometry: {type: mesh, path: a.obj}",
    )
    edit(
        drill_dir / "scene.yaml", "    surface: {relief: flutes", "    surface: {relief: smooth} #"
    )
    text = compile_expect_error(drill_dir / "task.yaml", "mesh path 'a.obj'", "symbolic link loop")
    assert "scene.yaml:29:" in text, text


def test_a_plan_path_in_a_symlink_loop(tmp_path: Path) -> None:
    (tmp_path / "p.json").symlink_to("q.json")
    (tmp_path / "q.json").symlink_to("p.json")
    for cmd in ("verify", "explain"):
        r = runner.invoke(app, [cmd, str(tmp_path / "p.json")])
        assert r.exit_code == 2 and "symbolic links" in r.output, r.output
