"""``costream prompt``: the LLM-facing prompt that asks for a task file.

Renders ``templates/llm_prompt.md.j2`` (sandboxed jinja2, ``StrictUndefined``) with:

* the JSON Schema of the task file (:func:`costream_compiler.json_schemas.schema_text`);
* the profile library with what each profile means and its resolved numbers
  (:func:`costream_compiler.explain.resolved_profiles`) — the model picks IDs, never
  numbers;
* the stage templates with their documented parameters;
* one worked example (the drill insertion task and its scene);
* the user's Scene Summary and instruction;
* the repair loop: ``costream compile --format json`` / ``costream lint --format json``
  output to paste back, with its fields.

The scene file is read with the same safe loader and validated against the Scene schema
first, so a prompt is never built around a scene the compiler would reject.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from costream_compiler.data import data_dir
from costream_compiler.templates import TEMPLATES_DIR, available_templates, template_info

PROMPT_TEMPLATE = "llm_prompt.md.j2"
#: the worked example (examples/drill_insertion, installed as package data)
EXAMPLE_DIR = data_dir("examples") / "drill_insertion"

#: The structured error format of ``costream compile --format json`` (cli.py ``_fail``).
REPAIR_FIELDS = (
    "code",
    "message",
    "file",
    "line",
    "column",
    "path",
    "expected",
    "choices",
    "suggestion",
)


def _strip_comments(text: str) -> str:
    """Drop whole-line ``#`` comments (modelines, prose) from example YAML."""
    return "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("#")) + "\n"


def prompt_context(
    instruction: str, scene_path: Path, platform: str = "franka_panda"
) -> dict[str, Any]:
    """Everything the prompt template is rendered with."""
    from costream_compiler.explain import resolved_profiles
    from costream_compiler.json_schemas import schema_text
    from costream_compiler.lint.rules import GUARDS_FOR, RULES
    from costream_compiler.schema.scene import Scene
    from costream_compiler.validation import validate_model
    from costream_compiler.yaml_loader import load_yaml_text, read_text_checked

    scene_text = read_text_checked(Path(scene_path), str(scene_path), "scene file")
    validate_model(Scene, load_yaml_text(scene_text, str(scene_path)))
    templates = [template_info(n) for n in available_templates()]
    return {
        "instruction": instruction,
        "platform": platform,
        "task_schema": schema_text("task"),
        "profiles": resolved_profiles(platform),
        "guards_for": GUARDS_FOR,
        "templates": templates,
        "example_task": _strip_comments((EXAMPLE_DIR / "task.yaml").read_text(encoding="utf-8")),
        "example_scene": _strip_comments((EXAMPLE_DIR / "scene.yaml").read_text(encoding="utf-8")),
        "scene_name": Path(scene_path).name,
        "scene_text": scene_text,
        "repair_fields": REPAIR_FIELDS,
        "lint_rules": [r for r in RULES.values() if r.id not in ("CS000",)],
    }


def render_prompt(instruction: str, scene_path: Path, platform: str = "franka_panda") -> str:
    """The prompt text (Markdown)."""
    from jinja2 import FileSystemLoader, StrictUndefined
    from jinja2.sandbox import SandboxedEnvironment

    env = SandboxedEnvironment(
        loader=FileSystemLoader(str(TEMPLATES_DIR)),
        undefined=StrictUndefined,
        autoescape=False,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    ctx = prompt_context(instruction, scene_path, platform)
    return env.get_template(PROMPT_TEMPLATE).render(**ctx)
