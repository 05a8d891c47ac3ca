"""Seeded mutations of YAML spec files for the fuzz suite (tests/compiler/test_fuzz.py).

Two families: structural mutations of the parsed data (then dumped back to YAML) and
textual mutations of the file itself (control characters, truncation, deep nesting,
aliases and tags, bad bytes). Each is a plain function ``(rng, data or text) -> ...`` so
a failing mutant is reproduced from its seed alone.
"""

from __future__ import annotations

import copy
import math
import random
from collections.abc import Callable
from typing import Any

import yaml

Path_ = tuple[str | int, ...]
#: libyaml's loader and dumper (the pure-Python ones take ~40 ms per example file).
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

EXTREME_NUMBERS = (
    1e30, -1e30, 1e308, -1e308, 1e-30, 0, 0.0, -0.0, -1, 2**63, -(2**63), 10**400,
    math.nan, math.inf, -math.inf, 1e6, 123456789, 3.0, -3.0, 0.5,
)  # fmt: skip
WEIRD_STRINGS = (
    "", " ", "x" * 5000, "é", "日本語", "\u202eevil", "😀", "a\x00b", "a\x07b", "\x1b[31mred",
    "null", "~", "true", "on", "1e999", ".nan", "-.inf", "0x1F", "2024-01-01", "\\", "'", '"',
    "fixture.bore.extra", "ghost", "ghost.part", "world", "tcp", "..", "../../etc/passwd",
    "/dev/zero", "a" * 70, "CS999", "\t", "\ufeff", "\ud7ff", "\U0010ffff",
)  # fmt: skip
WRONG_TYPES: tuple[Any, ...] = ("x", 7, 1.5, True, None, [1, 2], {"a": 1}, [], {})
UNKNOWN_KEYS = ("gains", "kp", "timeout_s", "__proto__", "<<", "class", "id", "extra", "Kind")
TAGS = (
    "!!python/object/apply:os.system ['true']", "!!binary aGVsbG8=", "!!set {a: null}",
    "!!omap [a: 1]", "!custom 1", "!!timestamp 2001-12-14", "!!str 1", "!!int x", "!!float 1",
    "!<tag:yaml.org,2002:python/none> x", "!!map {a: 1}", "!!seq [1]",
)  # fmt: skip


def leaves(data: Any, path: Path_ = ()) -> list[tuple[Path_, Any]]:
    """Every (path, value) in ``data``, containers included (root excluded)."""
    out: list[tuple[Path_, Any]] = []
    if isinstance(data, dict):
        for k, v in data.items():
            out.append(((*path, k), v))
            out += leaves(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out.append(((*path, i), v))
            out += leaves(v, (*path, i))
    return out


def _get(data: Any, path: Path_) -> Any:
    for p in path:
        data = data[p]
    return data


def _set(data: Any, path: Path_, value: Any) -> None:
    _get(data, path[:-1])[path[-1]] = value


def _pick(rng: random.Random, data: Any, want: Callable[[Any], bool]) -> Path_ | None:
    cands = [p for p, v in leaves(data) if want(v)]
    return rng.choice(cands) if cands else None


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


# --- structural mutations (on parsed data) ------------------------------------------------


def delete_key(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, lambda v: isinstance(v, dict) and v) or ()
    m = _get(d, p)
    if isinstance(m, dict) and m:
        del m[rng.choice(list(m))]


def wrong_type(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, lambda v: True)
    if p:
        _set(d, p, copy.deepcopy(rng.choice(WRONG_TYPES)))


def extreme_number(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, _is_num) or _pick(rng, d, lambda v: True)
    if p:
        _set(d, p, rng.choice(EXTREME_NUMBERS))


def scale_number(rng: random.Random, d: Any) -> None:
    """A plausible edit (often still valid): exercises feasibility checks, not the schema."""
    p = _pick(rng, d, _is_num)
    if p:
        v = _get(d, p)
        _set(d, p, v * rng.choice((0.0, 0.1, 0.5, 0.9, 1.1, 2.0, 5.0, -1.0)) + rng.gauss(0, 0.02))


def weird_string(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, lambda v: isinstance(v, str)) or _pick(rng, d, lambda v: True)
    if p:
        _set(d, p, rng.choice(WEIRD_STRINGS))


def unknown_key(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, lambda v: isinstance(v, dict))
    m = _get(d, p) if p else d
    if isinstance(m, dict):
        m[rng.choice(UNKNOWN_KEYS)] = rng.choice(WRONG_TYPES)


def dangling_reference(rng: random.Random, d: Any) -> None:
    refs = ("target", "task_frame", "tool", "held_object", "parent", "scene", "track_file")
    p = _pick(rng, d, lambda v: True)
    cands = [q for q, v in leaves(d) if q and q[-1] in refs and isinstance(v, str)]
    p = rng.choice(cands) if cands else p
    if p:
        _set(d, p, rng.choice(("ghost", "fixture.ghost", "ghost.bore", "drill_bit.nope", "tcp")))


def duplicate_entry(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, lambda v: isinstance(v, list) and v and isinstance(v[0], dict))
    if p:
        lst = _get(d, p)
        lst.insert(rng.randrange(len(lst) + 1), copy.deepcopy(rng.choice(lst)))


def huge_list(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, lambda v: isinstance(v, list) and v)
    if p:
        lst = _get(d, p)
        lst.extend(copy.deepcopy(lst[0]) for _ in range(rng.choice((10, 10, 200, 200, 2000))))


def swap_values(rng: random.Random, d: Any) -> None:
    items = leaves(d)
    if len(items) > 2:
        (p1, _), (_, v2) = rng.sample(items, 2)
        _set(d, p1, copy.deepcopy(v2))  # a copy: safe even when v2 contains p1


def empty_container(rng: random.Random, d: Any) -> None:
    p = _pick(rng, d, lambda v: isinstance(v, dict | list) and v)
    if p:
        _set(d, p, type(_get(d, p))())


STRUCTURAL = (
    delete_key, wrong_type, extreme_number, scale_number, weird_string, unknown_key,
    dangling_reference, duplicate_entry, huge_list, swap_values, empty_container,
)  # fmt: skip


# --- textual mutations (on the file's text) -----------------------------------------------


def _pos(rng: random.Random, text: str) -> int:
    return rng.randrange(len(text) + 1)


def control_char(rng: random.Random, t: str) -> str:
    c = chr(rng.choice((0, 1, 7, 8, 11, 12, 27, 127, 0x85, 0x9F, 0xFFFE)))
    i = _pos(rng, t)
    return t[:i] + c + t[i:]


def truncate(rng: random.Random, t: str) -> str:
    return t[: _pos(rng, t)]


def deep_nesting(rng: random.Random, t: str) -> str:
    n = rng.choice((30, 45, 100, 1000, 50_000))
    deep = "[" * n + "]" * n if rng.random() < 0.5 else "{a: " * n + "1" + "}" * n
    lines = t.splitlines()
    i = rng.randrange(len(lines))
    key = lines[i].split(":")[0] if ":" in lines[i] else "extra"
    lines[i] = f"{key}: {deep}"
    return "\n".join(lines) + "\n"


def block_nesting(rng: random.Random, t: str) -> str:
    n = rng.choice((40, 200, 2000))
    return t + "deep:\n" + "".join(" " * i + f"k{i}:\n" for i in range(1, n)) + " " * n + "1\n"


def alias_and_anchor(rng: random.Random, t: str) -> str:
    kind = rng.randrange(5)
    if kind == 0:  # billion laughs
        lines = ["lol0: &l0 [x]"]
        lines += [f"lol{i}: &l{i} [" + ",".join([f"*l{i - 1}"] * 9) + "]" for i in range(1, 10)]
        return t + "\n".join(lines) + "\n"
    if kind == 1:  # recursive alias
        return t + "rec: &r [1, *r]\n"
    if kind == 2:  # undefined alias
        return t + "bad: *nowhere\n"
    if kind == 3:  # merge key
        return t + "base: &b {x: 1}\nmerged:\n  <<: *b\n"
    # an alias reusing an existing mapping value (valid YAML; shared node)
    lines = t.splitlines()
    idx = [i for i, ln in enumerate(lines) if ln.rstrip().endswith(":") and ln.strip()]
    if not idx:
        return t
    i = rng.choice(idx)
    lines[i] = lines[i] + " &shared"
    return "\n".join(lines) + "\nagain: *shared\n"


def tag(rng: random.Random, t: str) -> str:
    lines = t.splitlines()
    idx = [i for i, ln in enumerate(lines) if ": " in ln and not ln.strip().startswith("#")]
    if not idx:
        return t
    i = rng.choice(idx)
    k, _, _ = lines[i].partition(": ")
    lines[i] = f"{k}: {rng.choice(TAGS)}"
    return "\n".join(lines) + "\n"


def duplicate_line(rng: random.Random, t: str) -> str:
    lines = t.splitlines()
    i = rng.randrange(len(lines))
    lines.insert(i, lines[i])
    return "\n".join(lines) + "\n"


def indent_shift(rng: random.Random, t: str) -> str:
    lines = t.splitlines()
    i = rng.randrange(len(lines))
    lines[i] = (
        rng.choice(("\t", " ", "   ")) + lines[i] if rng.random() < 0.7 else lines[i].lstrip()
    )
    return "\n".join(lines) + "\n"


def number_literal(rng: random.Random, t: str) -> str:
    """Replace a number in the text with a literal PyYAML and JSON treat specially."""
    import re

    nums = list(re.finditer(r"(?<![\w.])-?\d+\.?\d*(e-?\d+)?(?![\w.])", t))
    if not nums:
        return t
    m = rng.choice(nums)
    lit = rng.choice(
        ("1e999", "-1e999", ".nan", ".inf", "-.Inf", "NaN", "1_000", "0o17", "0x1f", "1e30",
         "1e-400", "+1", "1.", "0b101", "190:20:30", "99999999999999999999999")
    )  # fmt: skip
    return t[: m.start()] + lit + t[m.end() :]


def line_endings(rng: random.Random, t: str) -> str:
    return rng.choice(("\ufeff" + t, t.replace("\n", "\r\n"), t.replace("\n", "\r")))


TEXTUAL = (
    control_char, truncate, deep_nesting, block_nesting, alias_and_anchor, tag,
    duplicate_line, indent_shift, number_literal, line_endings,
)  # fmt: skip


#: Bytes-level damage, applied to the UTF-8 encoding.
def bad_bytes(rng: random.Random, raw: bytes) -> bytes:
    i = rng.randrange(len(raw) + 1)
    return raw[:i] + rng.choice((b"\xff", b"\xc3", b"\xed\xa0\x80", b"\x00", b"\xfe\xff")) + raw[i:]


def mutate(rng: random.Random, text: str) -> tuple[bytes, list[str]]:
    """One mutant of ``text``: 1-3 operations; returns the bytes and the operation names."""
    ops: list[str] = []
    data = yaml.load(text, Loader=_LOADER)
    n = rng.choice((1, 1, 1, 2, 3))
    structural = [rng.choice(STRUCTURAL) for _ in range(n)] if rng.random() < 0.6 else []
    if structural:
        for op in structural:
            op(rng, data)
            ops.append(op.__name__)
        try:
            text = yaml.dump(
                data, Dumper=_DUMPER, sort_keys=False, allow_unicode=rng.random() < 0.5
            )
        except (yaml.YAMLError, RecursionError, ValueError):
            ops.append("dump-failed")
    else:
        for _ in range(n):
            op = rng.choice(TEXTUAL)
            text = op(rng, text)
            ops.append(op.__name__)
    try:
        raw = text.encode("utf-8", "surrogatepass")
    except UnicodeEncodeError:
        raw = text.encode("utf-8", "replace")
    if rng.random() < 0.04:
        raw = bad_bytes(rng, raw)
        ops.append("bad_bytes")
    return raw, ops
