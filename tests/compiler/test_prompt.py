"""`costream prompt`: schema, every profile ID, templates, example, scene and instruction."""

from __future__ import annotations

import json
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
    return r.stdout


def test_prompt_contains_everything_the_model_needs() -> None:
    text = _prompt()
    assert INSTRUCTION in text
    for pid in (*get_args(ControllerProfileId), *get_args(GuardProfileId)):
        assert f"`{pid}`" in text, pid
    for name in available_templates():
        assert f"- `{name}`: " in text
    assert "  - `depth_m`*: length_m — insertion depth past the mouth" in text
    assert "fixture.bore" in text and "drill_bit.shank" in text  # scene and worked example
    assert "kind: insert" in text  # the hand-written example stages
    assert '"choices"' in text and '"rule"' in text  # the repair rounds' format
    assert "{{" not in text and "{%" not in text


def test_prompt_schema_digest_names_every_type_and_choice() -> None:
    """The digest, not the 80 KB schema: every stage kind, every enum value of the
    stage fields the model picks, every type a task reaches (the scene's left out)."""
    text = _prompt()
    assert schema_text("task").strip() not in text
    schema = json.loads(schema_text("task"))
    kinds = schema["properties"]["stages"]["anyOf"][0]["items"]["discriminator"]["mapping"]
    stage_lines = [ln for ln in text.splitlines() if ln.startswith("- Stage with kind ")]
    listed = {k for ln in stage_lines for k in ln.split(":")[0].split()[-1].split("|")}
    assert listed == set(kinds)
    for d in ("Execution", "Guards", "Composition", "Ownership", "RecoveryRule"):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"- {d} "))
        for prop in schema["$defs"][d]["properties"].values():
            for v in prop.get("enum", []):
                assert v in line, (d, v)
    assert "- SceneObject" not in text and "- Scene " not in text


def test_prompt_is_compact_and_prints_its_size(tmp_path: Path) -> None:
    from costream_compiler.prompt import estimate_tokens

    text = _prompt()
    assert estimate_tokens(text) < 10_000  # issue #33/#34: well under 16k tokens
    out = tmp_path / "p.md"
    r = runner.invoke(app, ["prompt", "--scene", str(SCENE), "-o", str(out), INSTRUCTION])
    assert r.exit_code == 0
    assert f"about {estimate_tokens(text)} tokens (characters / 4)" in r.output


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
