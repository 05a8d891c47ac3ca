"""A compact, line-per-type digest of a JSON Schema, for the LLM prompt.

The task file's JSON Schema is about 80 KB (20k tokens); most of it is the Scene Summary
(which a drafted task names by file, never writes inline) and JSON Schema's own verbosity.
:func:`schema_digest` renders each reachable ``$defs`` type on one line::

    Guards: profile*: delicate_placement|rigid_insertion|...; success: [motion_done|...]

``*`` marks a required field, ``= x`` its default, ``[T]`` a list, ``A|B`` the valid
choices, ``T?`` an optional (nullable) value, ``number 0..1`` a bounded number. A
discriminated union is ``Stage by kind: insert=InsertStage, ...``. Field descriptions are
kept to their first sentence.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Any

#: a type's description is cut to its first sentence, at most this long; a field's shorter
DESCRIPTION_CHARS = 160
FIELD_DESCRIPTION_CHARS = 100


def _ref_name(ref: str) -> str:
    return ref.rsplit("/", 1)[-1]


def _first_sentence(text: str, limit: int = DESCRIPTION_CHARS) -> str:
    text = " ".join(text.split())
    m = re.search(r"(?<=[a-z0-9)\]])\.(\s|$)", text)
    s = text[: m.start() + 1] if m else text
    return s if len(s) <= limit else s[: limit - 1] + "…"


def _common_suffix(names: list[str]) -> str:
    """``Stage`` for ``InsertStage``, ``GraspStage``: the longest common CamelCase tail."""
    words = [re.findall(r"[A-Z][a-z0-9]*", n) for n in names]
    tail: list[str] = []
    while words and all(len(w) > len(tail) for w in words):
        cand = {w[-1 - len(tail)] for w in words}
        if len(cand) != 1:
            break
        tail.insert(0, cand.pop())
    return "".join(tail)


def _num(v: float) -> str:
    return f"{v:g}"


class _Digest:
    def __init__(self, schema: dict[str, Any], skip: Iterable[str]) -> None:
        self.defs: dict[str, Any] = schema.get("$defs", {})
        self.skip = set(skip)
        self.order: list[str | tuple[str, str, tuple[tuple[str, str], ...]]] = []

    def use(self, name: str) -> str:
        if name not in self.order and name not in self.skip:
            self.order.append(name)
        return name

    def type_of(self, s: dict[str, Any]) -> str:
        if "$ref" in s:
            return self.use(_ref_name(s["$ref"]))
        if "const" in s:
            return f'"{s["const"]}"'
        if "enum" in s:
            return "|".join(str(v) for v in s["enum"])
        if "discriminator" in s and "oneOf" in s:
            d = s["discriminator"]
            members = {k: _ref_name(v) for k, v in d["mapping"].items()}
            name = _common_suffix(list(members.values())) or "Union"
            key = (name, d["propertyName"], tuple(members.items()))
            if key not in self.order:
                self.order.append(key)
            return f"{name} (by {d['propertyName']})"
        for key in ("anyOf", "oneOf"):
            if key in s:
                alts = [a for a in s[key] if a.get("type") != "null"]
                alts = [a for a in alts if _ref_name(a.get("$ref", "")) not in self.skip]
                nullable = len(alts) < len(s[key]) and any(a.get("type") == "null" for a in s[key])
                inner = " or ".join(self.type_of(a) for a in alts)
                if len(alts) > 1 and all("enum" in a for a in alts):
                    inner = "|".join(str(v) for a in alts for v in a["enum"])
                return inner + ("?" if nullable else "")
        t = s.get("type")
        if t == "array":
            item = self.type_of(s.get("items", {}))
            n = ""
            if "minItems" in s and s.get("minItems") == s.get("maxItems"):
                n = f" x{s['minItems']}"
            elif "minItems" in s and s["minItems"] > 0:
                n = f" ≥{s['minItems']}"
            return f"[{item}]{n}"
        if t == "object":
            return "{...}"
        if t in ("number", "integer"):
            lo = s.get("minimum", s.get("exclusiveMinimum"))
            hi = s.get("maximum", s.get("exclusiveMaximum"))
            if lo is not None and hi is not None:
                return f"{t} {_num(lo)}..{_num(hi)}"
            if lo is not None:
                return f"{t} ≥{_num(lo)}"
            return str(t)
        if t == "string":
            return "id" if s.get("pattern", "").startswith("^[A-Za-z_]") else "str"
        return str(t or "any")

    def fields(self, s: dict[str, Any]) -> str:
        req = set(s.get("required", ()))
        parts = []
        for name, p in s.get("properties", {}).items():
            if name in self.skip:
                continue
            text = f"{name}{'*' if name in req else ''}: {self.type_of(p)}"
            default = p.get("default")
            if default not in (None, "", [], {}):
                text += f" = {default}"
            if p.get("description") and "$ref" not in p:  # a type's own line describes it
                text += f" ({_first_sentence(p['description'], FIELD_DESCRIPTION_CHARS)})"
            parts.append(text)
        return "; ".join(parts)

    def union_lines(self, name: str, prop: str, members: tuple[tuple[str, str], ...]) -> list[str]:
        """Members with the same fields (but the discriminator) share one line."""
        groups: dict[str, list[str]] = {}
        for value, ref in members:
            s = dict(self.defs[ref])
            s["properties"] = {k: v for k, v in s.get("properties", {}).items() if k != prop}
            groups.setdefault(self.fields(s), []).append(value)
        lines = []
        for f, values in groups.items():
            head = f"{name} with {prop} {'|'.join(values)}"
            desc = self.defs[members[[v for v, _ in members].index(values[0])][1]].get(
                "description"
            )
            if len(values) == 1 and desc:
                head += f" — {_first_sentence(desc)}"
            lines.append(f"- {head}: {f}")
        return lines

    def line(self, name: str) -> str:
        s = self.defs[name]
        head = name
        if s.get("description"):
            head += f" — {_first_sentence(s['description'])}"
        return f"- {head}: {self.fields(s) or self.type_of(s)}"


def schema_digest(schema: dict[str, Any], skip: Iterable[str] = ()) -> str:
    """The digest of ``schema`` (its top-level fields, then every type they reach).

    ``skip``: type names and field names left out (e.g. ``Scene`` when the task names its
    scene file, ``evaluation``)."""
    d = _Digest(schema, skip)
    lines = [f"- {schema.get('title', 'root')} (the file): {d.fields(schema)}"]
    i = 0
    while i < len(d.order):
        entry = d.order[i]
        lines += d.union_lines(*entry) if isinstance(entry, tuple) else [d.line(entry)]
        i += 1
    return "\n".join(lines)
