"""specs/ holds the JSON Schemas; they must match the models, and examples must validate."""

import json

import jsonschema
import pytest

from costream_compiler.json_schemas import SCHEMAS, schema_text
from costream_compiler.yaml_loader import load_yaml_file
from tests.conftest import EXAMPLES, REPO


@pytest.mark.parametrize("name", list(SCHEMAS))
def test_checked_in_schema_is_current(name):
    path = REPO / "specs" / f"{name}.schema.json"
    assert path.read_text() == schema_text(name), (
        f"specs/{name}.schema.json drifted from the models: run "
        "`costream schema all --out-dir specs`"
    )


@pytest.mark.parametrize("task", sorted(EXAMPLES.glob("*/task.yaml")), ids=lambda p: p.parent.name)
def test_examples_have_modeline_and_validate(task):
    first = task.read_text().splitlines()[0]
    assert first.startswith("# yaml-language-server: $schema=")
    target = (task.parent / first.split("$schema=")[1]).resolve()
    assert target.is_file()
    schema = json.loads(target.read_text())
    jsonschema.Draft202012Validator(schema).validate(load_yaml_file(task).data)
