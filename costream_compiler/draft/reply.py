"""What a model answered, taken as data: the task file's text out of a chat reply.

A reply is taken when it is the task file as YAML or JSON, with or without one Markdown
code fence around it (prose around a single fenced block is tolerated). It is parsed by
the project's safe YAML loader (:func:`costream_compiler.yaml_loader.load_yaml_text`: its
size, node, depth and character limits, safe tags only), and it must be a mapping that
names the given scene file and no other file. Anything else raises :class:`ReplyError`
with a located :class:`~costream_compiler.errors.Diagnostic` that goes back to the model
as the next round's feedback, never a crash.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import PurePosixPath
from typing import Any

from costream_compiler.errors import Diagnostic, InputError, SourceLocation

#: a fenced block: ```yaml / ```yml / ```json / ``` ... ```
_FENCE = re.compile(
    r"^[ \t]*(`{3,}|~{3,})[ \t]*([A-Za-z0-9_+-]*)[^\n]*\n(.*?)^[ \t]*\1[ \t]*$",
    re.MULTILINE | re.DOTALL,
)
_FENCE_LANGS = {"", "yaml", "yml", "json"}
#: keys whose string values name files (the scene, a keypoint track)
_FILE_KEYS = re.compile(r"^(scene|path|file|.*_file)$")
#: top-level keys of which a task file has at least one besides ``scene``
_TASK_KEYS = {"instruction", "stages", "template"}


class ReplyError(InputError):
    """The reply is not a task file for the given scene (a diagnostic for the model)."""


@dataclass
class TaskReply:
    """The task file's text as it will be written and compiled, and how it was found."""

    text: str
    fenced: bool
    from_json: bool


def _not_a_task(message: str, file: str, expected: str | None = None) -> ReplyError:
    return ReplyError(
        Diagnostic(message, SourceLocation(file, 1, 1, ""), expected=expected, code="not-a-task")
    )


def extract_text(reply: str, file: str) -> tuple[str, bool]:
    """The document inside ``reply``: the one fenced block when there is one, else the
    whole reply. More than one block is refused (which one would be the task?)."""
    blocks = [m for m in _FENCE.finditer(reply) if m.group(2).lower() in _FENCE_LANGS]
    if len(blocks) > 1:
        raise _not_a_task(
            f"the reply has {len(blocks)} code blocks; answer with one task file only",
            file,
            "one YAML or JSON document",
        )
    if blocks:
        return blocks[0].group(3), True
    return reply.strip() + "\n", False


def _file_names(data: Any, path: tuple[str | int, ...] = ()) -> list[tuple[tuple, str]]:
    """Every string value under a key that names a file, with its path."""
    out: list[tuple[tuple, str]] = []
    if isinstance(data, dict):
        for k, v in data.items():
            if isinstance(v, str) and _FILE_KEYS.match(str(k)):
                out.append(((*path, k), v))
            else:
                out += _file_names(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _file_names(v, (*path, i))
    return out


def _inside_folder(name: str) -> bool:
    p = PurePosixPath(name.replace("\\", "/"))
    return not p.is_absolute() and ".." not in p.parts and ":" not in name


def parse_reply(reply: str, scene_name: str, file: str = "task.yaml") -> TaskReply:
    """The task file in ``reply``, checked as data: raises :class:`ReplyError` (or the
    loader's :class:`InputError`) with a located diagnostic otherwise."""
    from costream_compiler.yaml_loader import MAX_FILE_BYTES, load_yaml_text

    if not reply.strip():
        raise _not_a_task("the reply is empty", file, "the task file as YAML")
    if len(reply.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise _not_a_task(f"the reply is longer than {MAX_FILE_BYTES} bytes", file)
    text, fenced = extract_text(reply, file)
    from_json = False
    try:
        loaded = load_yaml_text(text, file)
    except InputError as yaml_error:
        # JSON that YAML refuses (tabs as indentation): re-indent it, then the same loader
        try:
            data = json.loads(text)
        except (ValueError, RecursionError):
            raise yaml_error from None
        text, from_json = json.dumps(data, indent=2, ensure_ascii=False) + "\n", True
        loaded = load_yaml_text(text, file)
    data = loaded.data
    if not isinstance(data, dict) or not (_TASK_KEYS & set(map(str, data))):
        what = type(data).__name__ if not isinstance(data, str) else "text, not YAML"
        raise _not_a_task(
            f"the reply is not a task file (a YAML mapping with instruction, platform, scene "
            f"and stages or template), it parses as {what}",
            file,
            "the task file only, as YAML or JSON",
        )
    scene = data.get("scene")
    if not isinstance(scene, str) or scene != scene_name:
        given = "an inline scene" if isinstance(scene, dict) else repr(scene)
        raise ReplyError(
            Diagnostic(
                f"scene must name the given scene file, not {given}",
                loaded.location(("scene",)),
                expected=f"scene: {scene_name}",
                choices=(scene_name,),
                code="scene-file",
                given=scene if isinstance(scene, str) else None,
            )
        )
    for path, name in _file_names(data):
        if path != ("scene",) and not _inside_folder(name):
            raise ReplyError(
                Diagnostic(
                    f"'{name}' names a file outside the scene's folder",
                    loaded.location(path),
                    expected="a file name relative to the scene's folder",
                    code="path-escape",
                )
            )
    return TaskReply(text, fenced, from_json)
