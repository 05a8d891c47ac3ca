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
from costream_plan.safe_io import SafeIOError, read_text_file

#: libyaml's composer when PyYAML was built with it (5-10x faster), else the pure-Python one.
_COMPOSE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

MAX_FILE_BYTES = 1_000_000
MAX_NODES = 200_000
#: Deepest nesting of mappings and sequences accepted. A task file needs about 8 levels;
#: libyaml's C composer segfaults from ~30 000 levels and our walker would exhaust Python's
#: recursion at ~1000, so depth is checked on the event stream before composing.
MAX_DEPTH = 40

#: Characters YAML 1.1 does not allow in a stream (C0 controls but tab, LF, CR; DEL; C1 but
#: NEL; surrogates; U+FFFE/U+FFFF). libyaml refuses them with a character offset only.
_BAD_STREAM_CHARS = re.compile(
    "[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x84\x86-\x9f\ud800-\udfff\ufffe\uffff]"
)
#: Control characters refused inside values (they can arrive through escapes, "\0").
_BAD_VALUE_CHARS = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")

YamlPath = tuple[str | int, ...]


#: (line, column, end column or None) of a node; 1-based, the end exclusive and only when
#: the node ends on the line it starts on.
Span = tuple[int, int, int | None]


@dataclass
class LoadedYaml:
    """Data loaded from one YAML document with the position of every node.

    ``marks`` maps a path to where it is written: the key of a mapping entry, else the
    node. ``spans`` / ``key_spans`` give the extent of each value and key for carets;
    ``text`` is the document's source (None when its lines are not the file's own, as
    for an expanded template), for the source line under an error.
    """

    file: str
    data: Any
    marks: dict[YamlPath, tuple[int, int]] = field(default_factory=dict)
    spans: dict[YamlPath, Span] = field(default_factory=dict)
    key_spans: dict[YamlPath, Span] = field(default_factory=dict)
    text: str | None = field(default=None, repr=False)
    _lines: list[str] | None = field(default=None, init=False, repr=False, compare=False)

    def location(self, path: YamlPath, at_key: bool = False) -> SourceLocation:
        """Location of ``path``, or of its nearest ancestor that exists in the file.

        It points at the value (``controller_profile: soft_insert`` -> ``soft_insert``)
        when the value starts on its key's line, else (a block mapping or list below, or
        ``at_key``: an unknown or duplicate key) at the key.
        """
        p = tuple(path)
        while p and p not in self.marks:
            p = p[:-1]
        line, col = self.marks.get(p, (None, None))
        end: int | None = None
        key, val = self.key_spans.get(p), self.spans.get(p)
        if key is not None and (at_key or val is None or val[0] != key[0]):
            line, col, end = key
        elif val is not None:
            line, col, end = val
        if self._lines is None and self.text is not None:
            self._lines = self.text.split("\n")
        src = (
            self._lines[line - 1] if self._lines and line and 0 < line <= len(self._lines) else None
        )
        return SourceLocation(self.file, line, col, format_yaml_path(path), end, src)

    def remap_lines(self, line_map: list[int]) -> None:
        """Move every position to ``line_map[line - 1]`` (the template line that wrote it);
        the source text no longer matches those lines, so it is dropped."""

        def to(ln: int) -> int:
            return line_map[ln - 1] if 1 <= ln <= len(line_map) else ln

        self.marks = {p: (to(ln), col) for p, (ln, col) in self.marks.items()}
        self.spans = {p: (to(ln), c, e) for p, (ln, c, e) in self.spans.items()}
        self.key_spans = {p: (to(ln), c, e) for p, (ln, c, e) in self.key_spans.items()}
        self.text = self._lines = None


def _source_line(text: str | None, line: int | None) -> str | None:
    if text is None or line is None or line < 1:
        return None
    lines = text.split("\n")
    return lines[line - 1] if line <= len(lines) else None


def _error(
    file: str,
    message: str,
    line: int | None = None,
    col: int | None = None,
    path: YamlPath = (),
    code: str = "yaml",
    text: str | None = None,
) -> InputError:
    loc = SourceLocation(
        file, line, col, format_yaml_path(path), source_line=_source_line(text, line)
    )
    return InputError(Diagnostic(message, loc, code=code))


def read_text_checked(path: Path, display: str | None = None, what: str = "YAML file") -> str:
    """Read a text input file, refusing missing, special, oversized, binary and empty files.

    Only regular files are read (a directory, FIFO or device is refused without blocking)
    and the size cap holds while reading (:func:`costream_plan.safe_io.read_text_file`).
    """
    name = display or str(path)
    try:
        text = read_text_file(path, what=what, max_bytes=MAX_FILE_BYTES)
    except SafeIOError as e:
        raise _error(name, e.message, e.line, e.column, code=e.code) from None
    if not text.strip() or all(
        ln.strip().startswith("#") or not ln.strip() for ln in text.splitlines()
    ):
        raise _error(name, "empty file, expected a YAML mapping", line=1, col=1, code="empty")
    return text


def _at(node: yaml.Node) -> tuple[int, int]:
    """1-based (line, column) of a node."""
    return node.start_mark.line + 1, node.start_mark.column + 1


def _span(node: yaml.Node) -> Span:
    start, end = node.start_mark, node.end_mark
    same_line = end is not None and end.line == start.line and end.column > start.column
    return start.line + 1, start.column + 1, end.column + 1 if same_line else None


class _Builder:
    def __init__(self, file: str, text: str | None = None) -> None:
        self.file = file
        self.text = text
        self.count = 0
        self.marks: dict[YamlPath, tuple[int, int]] = {}
        self.spans: dict[YamlPath, Span] = {}
        self.key_spans: dict[YamlPath, Span] = {}
        self._scalar = yaml.SafeLoader("")
        self._open: set[int] = set()  # ids of the nodes being built (alias cycle check)

    def build(self, node: yaml.Node, path: YamlPath) -> Any:
        if id(node) in self._open:  # an alias to an ancestor of itself: `a: &x [*x]`
            raise _error(
                self.file,
                "recursive alias (a node contains itself); refusing to expand it",
                *_at(node),
                path,
                code="alias-bomb",
                text=self.text,
            )
        if len(path) > MAX_DEPTH:
            raise _error(
                self.file,
                f"nested deeper than {MAX_DEPTH} levels",
                *_at(node),
                path[:MAX_DEPTH],
                code="too-deep",
                text=self.text,
            )
        self._open.add(id(node))
        try:
            return self._build(node, path)
        finally:
            self._open.discard(id(node))

    def _build(self, node: yaml.Node, path: YamlPath) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise _error(
                self.file,
                f"document expands to more than {MAX_NODES} nodes (alias bomb?); "
                "refusing to expand it",
                *_at(node),
                path,
                code="alias-bomb",
                text=self.text,
            )
        self.marks.setdefault(path, _at(node))
        self.spans[path] = _span(node)
        if (
            isinstance(node, yaml.MappingNode | yaml.SequenceNode)
            and node.tag not in _SAFE_COLLECTION_TAGS
        ):
            raise _error(
                self.file,
                f"unsupported YAML tag {node.tag} (only plain mappings and lists)",
                *_at(node),
                path,
                code="yaml-tag",
                text=self.text,
            )
        if isinstance(node, yaml.MappingNode):
            out: dict[str, Any] = {}
            for k_node, v_node in node.value:
                if k_node.tag == "tag:yaml.org,2002:merge":
                    raise _error(
                        self.file,
                        "YAML merge keys ('<<') are not supported",
                        *_at(k_node),
                        path,
                        text=self.text,
                    )
                if not isinstance(k_node, yaml.ScalarNode):
                    raise _error(
                        self.file,
                        "mapping keys must be plain strings",
                        *_at(k_node),
                        path,
                        text=self.text,
                    )
                key = str(k_node.value)  # keys stay strings: YAML 1.1 would make `on` True
                self._check_chars(key, k_node, path)
                if key in out:
                    raise _error(
                        self.file,
                        f"duplicate key '{key}'",
                        *_at(k_node),
                        (*path, key),
                        code="duplicate-key",
                        text=self.text,
                    )
                self.marks[(*path, key)] = (*_at(k_node),)
                self.key_spans[(*path, key)] = _span(k_node)
                out[key] = self.build(v_node, (*path, key))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, (*path, i)) for i, v in enumerate(node.value)]
        if node.tag == "tag:yaml.org,2002:timestamp" and not node.style:
            return node.value  # an unquoted date stays the text it is (no datetime objects)
        if node.tag not in _SAFE_SCALAR_TAGS:
            raise _error(
                self.file,
                f"unsupported YAML tag {node.tag}",
                *_at(node),
                path,
                code="yaml-tag",
                text=self.text,
            )
        if node.tag == "tag:yaml.org,2002:str":
            self._check_chars(node.value, node, path)
        if (
            node.tag == "tag:yaml.org,2002:str"
            and not node.style  # plain scalar ("" from libyaml, None from PyYAML)
            and _YAML12_FLOAT.match(node.value)
        ):
            return float(node.value)  # YAML 1.2 float such as 1e9, which PyYAML reads as str
        if node.tag == "tag:yaml.org,2002:bool" and node.value.lower() not in ("true", "false"):
            return node.value  # YAML 1.2: `on`, `yes`, `off`, `no` are strings, not booleans
        try:
            return self._scalar.construct_object(node)
        except (ValueError, OverflowError, yaml.YAMLError):  # e.g. `!!int x`, `!!float y`
            kind = node.tag.rsplit(":", 1)[-1]
            raise _error(
                self.file,
                f"{node.value[:40]!r} is not a valid {kind}",
                *_at(node),
                path,
                code="yaml-tag",
                text=self.text,
            ) from None

    def _check_chars(self, value: str, node: yaml.Node, path: YamlPath) -> None:
        m = _BAD_VALUE_CHARS.search(value)
        if m:
            raise _error(
                self.file,
                f"control character U+{ord(m.group()):04X} in a string value",
                *_at(node),
                path,
                code="control-char",
                text=self.text,
            )


_SAFE_COLLECTION_TAGS = {"tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"}

_YAML12_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")

_SAFE_SCALAR_TAGS = {
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
}


def _line_col(text: str, index: int) -> tuple[int, int]:
    """1-based (line, column) of character ``index`` in ``text``."""
    line = text.count("\n", 0, index) + 1
    return line, index - (text.rfind("\n", 0, index) + 1) + 1


def _check_stream(text: str, file: str) -> None:
    """Refuse characters YAML forbids and nesting deeper than MAX_DEPTH, located, before
    the composer (which gives only a character offset, or crashes on deep nesting)."""
    m = _BAD_STREAM_CHARS.search(text)
    if m:
        raise _error(
            file,
            f"control character U+{ord(m.group()):04X} is not allowed in YAML text",
            *_line_col(text, m.start()),
            code="control-char",
        )
    depth = 0
    starts = (yaml.SequenceStartEvent, yaml.MappingStartEvent)
    ends = (yaml.SequenceEndEvent, yaml.MappingEndEvent)
    try:
        for ev in yaml.parse(text, Loader=_COMPOSE_LOADER):
            if isinstance(ev, starts):
                depth += 1
                if depth > MAX_DEPTH:
                    raise _error(
                        file,
                        f"nested deeper than {MAX_DEPTH} levels",
                        ev.start_mark.line + 1,
                        ev.start_mark.column + 1,
                        code="too-deep",
                        text=text,
                    )
            elif isinstance(ev, ends):
                depth -= 1
    except yaml.YAMLError:
        return  # a syntax error: the composer reports it with its position


def _check_expansion(root: yaml.Node, file: str) -> None:
    """Refuse a document whose aliases expand to more than MAX_NODES nodes, or that
    contains itself, before building anything (sizes of shared nodes are memoised, so a
    "billion laughs" file costs microseconds, not a walk of the expansion)."""
    size: dict[int, int] = {}
    on_stack: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            kids = _children(node)
            size[key] = 1 + sum(size[id(c)] for c in kids)
            on_stack.discard(key)
            if size[key] > MAX_NODES:
                raise _error(
                    file,
                    f"document expands to more than {MAX_NODES} nodes (alias bomb?); "
                    "refusing to expand it",
                    *_at(node),
                    code="alias-bomb",
                )
            continue
        if key in size:
            continue
        if key in on_stack:
            raise _error(
                file,
                "recursive alias (a node contains itself); refusing to expand it",
                *_at(node),
                code="alias-bomb",
            )
        on_stack.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for kv in node.value for n in kv]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def load_yaml_text(text: str, file: str) -> LoadedYaml:
    """Parse YAML text into data + positions. Raises InputError with file/line/column."""
    _check_stream(text, file)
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
            text=text,
        ) from None
    except yaml.YAMLError as e:
        raise _error(file, f"YAML error: {e}", code="yaml-syntax") from None
    if node is None:
        raise _error(file, "empty document, expected a YAML mapping", 1, 1, code="empty")
    _check_expansion(node, file)
    b = _Builder(file, text)
    data = b.build(node, ())
    return LoadedYaml(file, data, b.marks, b.spans, b.key_spans, text)


def load_yaml_file(path: Path, display: str | None = None, what: str = "YAML file") -> LoadedYaml:
    """Read and parse one YAML file with all the input checks above."""
    name = display or str(path)
    return load_yaml_text(read_text_checked(path, name, what), name)
