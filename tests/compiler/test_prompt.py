"""`costream prompt`: schema, every profile ID, templates, example, scene and instruction."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import get_args

from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.json_schemas import schema_text
from costream_compiler.schema.common import ControllerProfileId, GuardProfileId
from costream_compiler.templates import available_templates

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "drill_insertion" / "scene.yaml"
runner = CliRunner()
INSTRUCTION = "insert the GPU into the top PCIe slot"


def _prompt() -> str:
    r = runner.invoke(app, ["prompt", "--scene", str(SCENE), INSTRUCTION])
    assert r.exit_code == 0, r.output
    return r.output


def test_prompt_contains_everything_the_model_needs() -> None:
    text = _prompt()
    assert INSTRUCTION in text
    assert schema_text("task").strip() in text
    for pid in (*get_args(ControllerProfileId), *get_args(GuardProfileId)):
        assert f"`{pid}`" in text, pid
    for name in available_templates():
        assert f"### `{name}`" in text
    assert "| `depth_m` | length_m | required |" in text
    assert "fixture.bore" in text and "drill_bit.shank" in text  # scene and worked example
    assert "kind: insert" in text  # the hand-written example stages
    assert "--format json" in text and '"choices"' in text  # the repair loop format
    assert "{{" not in text and "{%" not in text


def test_prompt_json_schema_block_parses() -> None:
    text = _prompt()
    block = re.search(r"```json\n(\{\n.*?\n\})\n```", text, re.DOTALL)
    assert block is not None
    assert json.loads(block.group(1))["$id"].endswith("task.schema.json")


def test_prompt_writes_file(tmp_path: Path) -> None:
    out = tmp_path / "p.md"
    r = runner.invoke(app, ["prompt", "--scene", str(SCENE), "-o", str(out), INSTRUCTION])
    assert r.exit_code == 0 and out.read_text() == _prompt()


def test_prompt_rejects_invalid_scene(tmp_path: Path) -> None:
    bad = tmp_path / "scene.yaml"
    bad.write_text("objects: []\nrobot: {q: [0, 0, 0, 0, 0, 0, 0]}\n")
    r = runner.invoke(app, ["prompt", "--scene", str(bad), INSTRUCTION])
    assert r.exit_code == 2
    r = runner.invoke(app, ["prompt", "--scene", str(tmp_path / "missing.yaml"), INSTRUCTION])
    assert r.exit_code == 2
