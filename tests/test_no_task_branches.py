"""No code path knows a task: the compiler, the runtime and the plan contract name no
example folder and no example object (issue: a new task enters through the Scene Summary,
the world builder, the judge and the templates, never through a branch on its name).

Reads every module's tokens: string literals and identifiers (docstrings and comments may
cite an example; code may not). An example object's id is refused as a whole string
literal or identifier, an example's folder name anywhere inside one."""

from __future__ import annotations

import io
import tokenize
from pathlib import Path

import yaml

from tests.conftest import EXAMPLES

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("costream_compiler", "costream_plan", "runtime")
#: the LLM prompt's worked example is data it shows, not a branch (costream_compiler/prompt.py)
ALLOWED = {("costream_compiler/prompt.py", "drill_insertion")}
#: object ids that are also ordinary words of the schema or the code
GENERIC = {"fixture"}


def _example_names() -> tuple[set[str], set[str]]:
    folders, objects = set(), set()
    for task in EXAMPLES.glob("*/task.yaml"):
        folders.add(task.parent.name)
        for scene in task.parent.glob("*.yaml"):
            doc = yaml.safe_load(scene.read_text())
            if isinstance(doc, dict) and "scene" in doc and isinstance(doc["scene"], dict):
                doc = doc["scene"]
            for o in (doc or {}).get("objects", []) if isinstance(doc, dict) else []:
                objects.add(str(o["id"]))
    return folders, objects - GENERIC


def _code_tokens(path: Path) -> list[tuple[int, str]]:
    """(line, text) of identifiers and non-docstring string literals."""
    out = []
    prev = tokenize.NEWLINE
    toks = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    for tok in toks:
        if tok.type == tokenize.STRING:
            # a string that starts a logical line is a docstring (or an expression statement)
            if prev not in (tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.NL):
                out.append((tok.start[0], tok.string.strip("\"'rbfu")))
        elif tok.type == tokenize.NAME:
            out.append((tok.start[0], tok.string))
        if tok.type not in (tokenize.COMMENT, tokenize.NL):
            prev = tok.type
    return out


def test_no_module_names_an_example_task_or_its_objects() -> None:
    folders, objects = _example_names()
    assert {"drill_insertion", "cup_to_plate"} <= folders and {"drill_bit", "cup"} <= objects
    hits = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            for line, text in _code_tokens(path):
                bad = [f for f in folders if f in text and (rel, f) not in ALLOWED]
                bad += [o for o in objects if text == o]
                hits += [f"{rel}:{line}: {b!r} in {text[:60]!r}" for b in bad]
    assert not hits, "task-specific names in code:\n" + "\n".join(hits)
