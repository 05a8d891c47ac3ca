"""The LLM prompt that asks for a task file: ``costream prompt`` prints it, ``costream
draft`` sends it (one prompt, one template).

Renders ``templates/llm_prompt.md.j2`` (sandboxed jinja2, ``StrictUndefined``) with:

* a digest of the task file's JSON Schema, one line per type
  (:func:`costream_compiler.schema_digest.schema_digest`; the full schema is
  ``costream schema task``), the Scene Summary's types left out: a task names its scene
  file;
* the profile IDs with one line each (the model picks IDs, never numbers) and the guard
  profiles each controller profile may run under;
* the stage templates with their parameters, one line each;
* one worked example (the drill insertion task, comments stripped);
* the user's Scene Summary (comments stripped) and instruction;
* the repair rounds: the located diagnostics that come back, with their fields.

The prompt was about 7.1k tokens (28.6 KB) for the drill insertion scene when this was
written (:func:`estimate_tokens`: characters / 4, the usual rule of thumb for English and
code under GPT-style BPE tokenizers; no tokenizer vocabulary is downloaded; the full task
schema alone is about 20k); ``costream prompt`` and ``costream draft`` print the estimate
on stderr.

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

#: Schema types and fields the prompt leaves out: the Scene Summary (a task names its
#: scene file), the evaluation block (``costream eval``'s) and lint suppressions.
DIGEST_SKIP = ("Scene", "evaluation", "lint")
#: characters per token of :func:`estimate_tokens`
CHARS_PER_TOKEN = 4


def estimate_tokens(text: str) -> int:
    """Tokens of ``text``, estimated as characters / 4 (rounded up): the usual figure for
    English prose and code under GPT-style BPE tokenizers, exact to within about 25 %."""
    return -(-len(text) // CHARS_PER_TOKEN)


def _first_sentence(text: str) -> str:
    from costream_compiler.schema_digest import _first_sentence as first

    return first(str(text))


def _strip_comments(text: str) -> str:
    """Drop whole-line ``#`` comments (modelines, prose) from example YAML."""
    return "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("#")) + "\n"


def _object_summary(scene_text: str, file: str) -> str:
    """ "`a` (grasps `g`; affordances `f`), `b`": what a task can name in a scene."""
    from costream_compiler.yaml_loader import load_yaml_text

    parts = []
    for o in load_yaml_text(scene_text, file).data.get("objects", []):
        names = []
        for what in ("grasps", "affordances"):
            ids = ", ".join(f"`{x['id']}`" for x in o.get(what) or [])
            if ids:
                names.append(f"{what} {ids}")
        parts.append(f"`{o['id']}`" + (f" ({'; '.join(names)})" if names else ""))
    return ", ".join(parts)


def prompt_context(
    instruction: str, scene_path: Path, platform: str = "franka_panda"
) -> dict[str, Any]:
    """Everything the prompt template is rendered with."""
    import json

    from costream_compiler.explain import resolved_profiles
    from costream_compiler.json_schemas import schema_text
    from costream_compiler.lint.rules import GUARDS_FOR, RULES
    from costream_compiler.schema.scene import Scene
    from costream_compiler.schema_digest import schema_digest
    from costream_compiler.validation import validate_model
    from costream_compiler.yaml_loader import load_yaml_text, read_text_checked

    scene_text = read_text_checked(Path(scene_path), str(scene_path), "scene file")
    validate_model(Scene, load_yaml_text(scene_text, str(scene_path)))
    templates = [template_info(n) for n in available_templates()]
    example_scene = (EXAMPLE_DIR / "scene.yaml").read_text(encoding="utf-8")
    return {
        "instruction": instruction,
        "platform": platform,
        "schema_digest": schema_digest(json.loads(schema_text("task")), DIGEST_SKIP),
        "profiles": resolved_profiles(platform),
        "guards_for": GUARDS_FOR,
        "templates": templates,
        "example_objects": _object_summary(example_scene, str(EXAMPLE_DIR / "scene.yaml")),
        "example_task": _strip_comments((EXAMPLE_DIR / "task.yaml").read_text(encoding="utf-8")),
        "scene_name": Path(scene_path).name,
        "scene_text": _strip_comments(scene_text),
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
    env.filters["first_sentence"] = _first_sentence
    ctx = prompt_context(instruction, scene_path, platform)
    return env.get_template(PROMPT_TEMPLATE).render(**ctx)
