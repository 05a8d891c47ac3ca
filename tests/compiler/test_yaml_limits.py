"""Parser limits of the safe YAML loader: each hostile construct is a located InputError,
fast, never a crash (libyaml's composer segfaults on ~30 000 levels of nesting)."""

from __future__ import annotations

import time

import pytest

from costream_compiler.errors import InputError
from costream_compiler.yaml_loader import MAX_DEPTH, load_yaml_text


def refused(text: str) -> str:
    t0 = time.perf_counter()
    with pytest.raises(InputError) as e:
        load_yaml_text(text, "t.yaml")
    assert time.perf_counter() - t0 < 2.0
    return str(e.value)


@pytest.mark.parametrize("n", [MAX_DEPTH + 1, 1000, 100_000])
def test_deep_flow_nesting_is_located(n: int) -> None:
    msg = refused("a: 1\nb: " + "[" * n + "]" * n + "\n")
    assert msg.startswith("t.yaml:2:") and (f"deeper than {MAX_DEPTH}" in msg or "depth" in msg)


def test_deep_block_nesting_is_located() -> None:
    text = "top:\n" + "".join(" " * i + f"k{i}:\n" for i in range(1, 300)) + " " * 300 + "1\n"
    assert f"nested deeper than {MAX_DEPTH} levels" in refused(text)


def test_nesting_within_the_limit_loads() -> None:
    n = MAX_DEPTH - 2
    assert load_yaml_text("a: " + "[" * n + "]" * n + "\n", "t.yaml").data["a"] is not None


def test_raw_control_character_has_line_and_column() -> None:
    msg = refused("a: 1\nb: 2\nc: x\x01y\n")
    assert msg.startswith("t.yaml:3:5: ") and "U+0001" in msg


def test_escaped_control_characters_in_values_and_keys() -> None:
    assert "c: control character U+0000" in refused('a: 1\nc: "x\\0y"\n')
    assert "control character U+001B" in refused('"k\\e": 1\n')


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("a: &x [1, *x]\n", "recursive alias"),
        ("a: &x {b: [*x]}\n", "recursive alias"),
        ("a: *nowhere\n", "YAML syntax error"),
        ("a: !!python/object/apply:os.system ['true']\n", "unsupported YAML tag"),
        ("a: !!set {x: null}\n", "unsupported YAML tag"),
        ("a: !custom {x: 1}\n", "unsupported YAML tag"),
        ("a: !!binary aGVsbG8=\n", "unsupported YAML tag"),
        ("a: !!int x\n", "is not a valid int"),
        ("a: !!float y\n", "is not a valid float"),
        ("base: &b {x: 1}\nm:\n  <<: *b\n", "merge keys"),
    ],
)
def test_aliases_and_tags(text: str, fragment: str) -> None:
    msg = refused(text)
    assert fragment in msg and msg.startswith("t.yaml:"), msg


def test_plain_values_stay_plain() -> None:
    data = load_yaml_text("d: 2024-01-01\nn: 1e3\no: on\ns: &s [1]\nt: *s\n", "t.yaml").data
    assert data == {"d": "2024-01-01", "n": 1000.0, "o": "on", "s": [1], "t": [1]}
