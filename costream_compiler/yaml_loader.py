"""Safe YAML loading that remembers where every value came from.

``load_yaml_file(path)`` returns a :class:`LoadedYaml`: plain Python data (dicts, lists,
scalars) plus a map from YAML path (a tuple such as ``("stages", 2, "guards")``) to its
line and column, so schema errors can name the exact place in the file.

Guards against hostile input, each an :class:`~costream_compiler.errors.InputError`:

* files over :data:`MAX_FILE_BYTES`, binary files (NUL bytes or not UTF-8), empty files;
* alias bombs ("billion laughs"): aliases are expanded by our own walker with a budget of
  :data:`MAX_NODES` constructed nodes, so a 9-level bomb fails in microseconds instead of
  allocating gigabytes;
* duplicate mapping keys (PyYAML silently keeps the last one);
* only YAML's safe scalar types are constructed (``yaml.SafeLoader`` resolution), never
  Python objects.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from costream_compiler.errors import Diagnostic, InputError, SourceLocation, format_yaml_path

#: libyaml's composer when PyYAML was built with it (5-10x faster), else the pure-Python one.
_COMPOSE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

MAX_FILE_BYTES = 1_000_000
MAX_NODES = 200_000

YamlPath = tuple[str | int, ...]


@dataclass
class LoadedYaml:
    """Data loaded from one YAML document with the position of every node."""

    file: str
    data: Any
    marks: dict[YamlPath, tuple[int, int]] = field(default_factory=dict)

    def location(self, path: YamlPath) -> SourceLocation:
        """Location of ``path``, or of its nearest ancestor that exists in the file."""
        p = tuple(path)
        while p and p not in self.marks:
            p = p[:-1]
        line, col = self.marks.get(p, (None, None))
        return SourceLocation(self.file, line, col, format_yaml_path(path))


def _error(
    file: str,
    message: str,
    line: int | None = None,
    col: int | None = None,
    path: YamlPath = (),
    code: str = "yaml",
) -> InputError:
    return InputError(
        Diagnostic(message, SourceLocation(file, line, col, format_yaml_path(path)), code=code)
    )


def read_text_checked(path: Path, display: str | None = None) -> str:
    """Read a text input file, refusing missing, oversized, binary and empty files."""
    name = display or str(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise _error(name, "file not found", code="missing-file") from None
    if path.is_dir():
        raise _error(name, "is a directory, expected a YAML file", code="missing-file")
    if size > MAX_FILE_BYTES:
        raise _error(
            name,
            f"file is {size} bytes, over the {MAX_FILE_BYTES}-byte limit for spec files",
            code="too-large",
        )
    raw = path.read_bytes()
    if b"\x00" in raw:
        raise _error(
            name, "binary file (contains NUL bytes), expected UTF-8 YAML text", code="binary"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _error(
            name, f"not UTF-8 text (bad byte at offset {e.start}), expected YAML", code="binary"
        ) from None
    if not text.strip() or all(
        ln.strip().startswith("#") or not ln.strip() for ln in text.splitlines()
    ):
        raise _error(name, "empty file, expected a YAML mapping", line=1, col=1, code="empty")
    return text


def _at(node: yaml.Node) -> tuple[int, int]:
    """1-based (line, column) of a node."""
    return node.start_mark.line + 1, node.start_mark.column + 1


class _Builder:
    def __init__(self, file: str) -> None:
        self.file = file
        self.count = 0
        self.marks: dict[YamlPath, tuple[int, int]] = {}
        self._scalar = yaml.SafeLoader("")

    def build(self, node: yaml.Node, path: YamlPath) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise _error(
                self.file,
                f"document expands to more than {MAX_NODES} nodes (alias bomb?); "
                "refusing to expand it",
                *_at(node),
                path,
                code="alias-bomb",
            )
        self.marks.setdefault(path, _at(node))
        if isinstance(node, yaml.MappingNode):
            out: dict[str, Any] = {}
            for k_node, v_node in node.value:
                if k_node.tag == "tag:yaml.org,2002:merge":
                    raise _error(
                        self.file,
                        "YAML merge keys ('<<') are not supported",
                        *_at(k_node),
                        path,
                    )
                if not isinstance(k_node, yaml.ScalarNode):
                    raise _error(
                        self.file,
                        "mapping keys must be plain strings",
                        *_at(k_node),
                        path,
                    )
                key = str(k_node.value)  # keys stay strings: YAML 1.1 would make `on` True
                if key in out:
                    raise _error(
                        self.file,
                        f"duplicate key '{key}'",
                        *_at(k_node),
                        (*path, key),
                        code="duplicate-key",
                    )
                self.marks[(*path, key)] = (*_at(k_node),)
                out[key] = self.build(v_node, (*path, key))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, (*path, i)) for i, v in enumerate(node.value)]
        if node.tag not in _SAFE_SCALAR_TAGS:
            raise _error(
                self.file,
                f"unsupported YAML tag {node.tag}",
                *_at(node),
                path,
            )
        if (
            node.tag == "tag:yaml.org,2002:str"
            and not node.style  # plain scalar ("" from libyaml, None from PyYAML)
            and _YAML12_FLOAT.match(node.value)
        ):
            return float(node.value)  # YAML 1.2 float such as 1e9, which PyYAML reads as str
        if node.tag == "tag:yaml.org,2002:bool" and node.value.lower() not in ("true", "false"):
            return node.value  # YAML 1.2: `on`, `yes`, `off`, `no` are strings, not booleans
        return self._scalar.construct_object(node)


_YAML12_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")

_SAFE_SCALAR_TAGS = {
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
}


def load_yaml_text(text: str, file: str) -> LoadedYaml:
    """Parse YAML text into data + positions. Raises InputError with file/line/column."""
    try:
        node = yaml.compose(text, Loader=_COMPOSE_LOADER)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        problem = e.problem or "YAML syntax error"
        ctx = f" ({e.context})" if e.context else ""
        raise _error(
            file,
            f"YAML syntax error: {problem}{ctx}",
            mark.line + 1 if mark else None,
            mark.column + 1 if mark else None,
            code="yaml-syntax",
        ) from None
    except yaml.YAMLError as e:
        raise _error(file, f"YAML error: {e}", code="yaml-syntax") from None
    if node is None:
        raise _error(file, "empty document, expected a YAML mapping", 1, 1, code="empty")
    b = _Builder(file)
    data = b.build(node, ())
    return LoadedYaml(file, data, b.marks)


def load_yaml_file(path: Path, display: str | None = None) -> LoadedYaml:
    """Read and parse one YAML file with all the input checks above."""
    name = display or str(path)
    return load_yaml_text(read_text_checked(path, name), name)
