"""JSON Schemas of the spec files, generated from the pydantic models.

``specs/`` holds them checked in (for editors: each example starts with a
yaml-language-server modeline pointing there); ``tests/compiler/test_schemas.py`` fails
when they drift from the models. Regenerate with ``costream schema all --out-dir specs``.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel, RootModel

from costream_compiler.schema.scene import Scene
from costream_compiler.schema.stage import Stage
from costream_compiler.schema.task import TaskFile
from costream_plan.model import Plan


class _StageSchema(RootModel[Stage]):
    pass


SCHEMAS: dict[str, type[BaseModel]] = {
    "task": TaskFile,
    "scene": Scene,
    "stage": _StageSchema,
    "plan": Plan,  # the compiled plan (costream_plan.model), the compiler-runtime contract
}


def schema_dict(name: str) -> dict[str, Any]:
    # plan files are JSON: validate them as they are read (mode="validation" of a JSON input)
    s = SCHEMAS[name].model_json_schema(by_alias=True)
    s["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    s["$id"] = f"https://costream.dev/specs/{name}.schema.json"
    return s


def schema_text(name: str) -> str:
    return json.dumps(schema_dict(name), indent=2, sort_keys=True) + "\n"
