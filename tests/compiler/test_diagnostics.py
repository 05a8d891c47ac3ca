"""Diagnostics in the style of ruff: the source line with a caret under the value, "did you
mean" over the valid choices, `lint --list-rules`, `--statistics` and `--format sarif`
(validated against the OASIS SARIF 2.1.0 schema shipped in fixtures/sarif/)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.errors import suggest
from costream_compiler.lint.rules import RULES
from costream_compiler.yaml_loader import load_yaml_text

runner = CliRunner()
SARIF_SCHEMA = Path(__file__).parent / "fixtures" / "sarif" / "sarif-schema-2.1.0.json"


def edit(path: Path, old: str, new: str) -> None:
    s = path.read_text()
    assert old in s, old
    path.write_text(s.replace(old, new, 1))


def caret_block(text: str, line_no: int) -> tuple[str, str]:
    """The source line shown for ``line_no`` and the caret line under it."""
    lines = text.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.startswith(f"{line_no} | "))
    return lines[i].split(" | ", 1)[1], lines[i + 1].split(" | ", 1)[1]


@pytest.fixture
def misspelt_profile(drill_dir: Path) -> Path:
    t = drill_dir / "task.yaml"
    edit(t, "controller_profile: compliant_insertion", "controller_profile: compliant_insertoin")
    return t


def test_compile_error_shows_the_line_a_caret_under_the_value_and_a_suggestion(
    misspelt_profile: Path, tmp_path: Path
) -> None:
    r = runner.invoke(app, ["compile", str(misspelt_profile), "-o", str(tmp_path / "p.json")])
    assert r.exit_code == 2 and not (tmp_path / "p.json").exists()
    m = re.search(r"task\.yaml:(\d+):(\d+): stages\[4\]\.execution\.controller_profile: ", r.output)
    assert m, r.output
    line, col = int(m.group(1)), int(m.group(2))
    source = misspelt_profile.read_text().splitlines()[line - 1]
    assert source.index("compliant_insertoin") == col - 1  # the value, not the key
    shown, carets = caret_block(r.output, line)
    assert shown == source
    assert carets == " " * (col - 1) + "^" * len("compliant_insertoin")
    assert "= help: did you mean 'compliant_insertion'?" in r.output
    assert "valid choices: free_space" in r.output  # the existing line is kept


def test_json_errors_carry_the_suggestion(misspelt_profile: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "p.json")
    r = runner.invoke(app, ["compile", str(misspelt_profile), "--format", "json", "-o", out])
    err = json.loads(r.output)["errors"][0]
    assert err["suggestion"] == "compliant_insertion" and err["column"] > 0


def test_an_unknown_key_is_marked_at_the_key_with_the_field_it_meant(drill_dir: Path) -> None:
    t = drill_dir / "task.yaml"
    edit(
        t,
        "    guards: {profile: delicate_placement, success: [motion_done], failure: [t",
        "    gaurds: {profile: delicate_placement, success: [motion_done], failure: [t",
    )
    r = runner.invoke(app, ["compile", str(t), "-o", str(drill_dir / "p.json")])
    assert r.exit_code == 2
    m = re.search(r"task\.yaml:(\d+):(\d+): stages\[0\]\.gaurds: unknown field", r.output)
    assert m, r.output
    shown, carets = caret_block(r.output, int(m.group(1)))
    assert carets.strip() == "^^^^^^" and shown[carets.index("^") :].startswith("gaurds:")
    assert "did you mean 'guards'?" in r.output


def test_an_unknown_object_suggests_the_object(drill_dir: Path) -> None:
    t = drill_dir / "task.yaml"
    edit(t, "    target: fixture.bore\n", "    target: fixtur.bore\n")
    r = runner.invoke(app, ["compile", str(t), "-o", str(drill_dir / "p.json")])
    assert r.exit_code == 2 and "did you mean 'fixture'?" in r.output
    assert "^^^^^^^^^^^" in r.output  # under `fixtur.bore`


def test_a_value_on_its_own_line_keeps_the_key_position() -> None:
    """A block mapping below its key: the key's line, so `# lint: ignore` comments and
    stage lines stay where they were."""
    ly = load_yaml_text("a:\n  b: 1\nc: [1, 2]\n", "t.yaml")
    assert (ly.location(("a",)).line, ly.location(("a",)).column) == (1, 1)
    loc = ly.location(("c",))
    assert (loc.line, loc.column, loc.end_column) == (3, 4, 10)
    assert ly.location(("c",), at_key=True).column == 1
    assert ly.location(("a", "b")).source_line == "  b: 1"


def test_a_long_line_is_shown_as_a_window_around_the_caret() -> None:
    from costream_compiler.errors import SNIPPET_WIDTH, SourceLocation, source_snippet

    line = "x: [" + ", ".join(["1"] * 400) + ", oops, " + ", ".join(["2"] * 400) + "]"
    col = line.index("oops") + 1
    shown, carets = source_snippet(SourceLocation("t", 1, col, "", col + 4, line)).split("\n")[1:]
    text, marks = shown.split(" | ", 1)[1], carets.split(" | ", 1)[1]
    assert len(text) <= SNIPPET_WIDTH + 2 and text.startswith("…") and text.endswith("…")
    assert text[marks.index("^") :].startswith("oops") and marks.strip() == "^^^^"


def test_suggest_only_near_misses() -> None:
    choices = ["compliant_insertion", "free_space", "force_press"]
    assert suggest("compliant_insertoin", choices) == "compliant_insertion"
    assert suggest("Free_Space", choices) == "free_space"
    assert suggest("compliant", choices) == "compliant_insertion"  # the one containing it
    assert suggest("f", choices) is None and suggest("fo", choices) is None
    assert suggest("teleport", choices) is None
    assert suggest("free_space", choices) is None  # valid: nothing to suggest


# --- lint ---------------------------------------------------------------------------------


def test_lint_text_shows_the_source_and_concise_does_not(misspelt_profile: Path) -> None:
    r = runner.invoke(app, ["lint", str(misspelt_profile)])
    assert r.exit_code == 1
    assert re.search(r"task\.yaml:\d+:\d+: CS100 \[error\]", r.output)
    assert "|       controller_profile: compliant_insertoin" in r.output
    assert "= help: did you mean 'compliant_insertion'?" in r.output
    r = runner.invoke(app, ["lint", str(misspelt_profile), "--format", "concise"])
    assert r.exit_code == 1 and " | " not in r.output and len(r.output.splitlines()) == 2


def test_lint_list_rules() -> None:
    r = runner.invoke(app, ["lint", "--list-rules"])
    assert r.exit_code == 0
    assert [ln.split()[0] for ln in r.output.splitlines()] == list(RULES)
    assert "residual-on-stiff-axis" in r.output
    r = runner.invoke(app, ["lint", "--list-rules", "--format", "json"])
    assert [x["rule"] for x in json.loads(r.output)] == list(RULES)


def test_lint_statistics_count_per_rule(misspelt_profile: Path, tmp_path: Path) -> None:
    import shutil

    other = tmp_path / "other"
    shutil.copytree(misspelt_profile.parent, other)
    t = other / "task.yaml"
    edit(t, "controller_profile: compliant_insertoin", "controller_profile: compliant_insertion")
    edit(t, "    target: fixture.bore\n", "    target: fixtur.bore\n")
    edit(t, "task_frame: fixture.bore, tool", "task_frame: fixtur.bore, tool")
    args = ["lint", str(misspelt_profile), str(t), "--statistics"]
    r = runner.invoke(app, args)
    assert r.exit_code == 1, r.output
    rows = [ln.split("\t") for ln in r.output.splitlines() if "\t" in ln]
    assert [(row[0].strip(), row[1]) for row in rows] == [("2", "CS101"), ("1", "CS100")]
    assert "Found 3 findings in 2 files" in r.output
    r = runner.invoke(app, [*args, "--format", "json"])
    assert [(s["rule"], s["count"]) for s in json.loads(r.output)] == [
        ("CS101", 2),
        ("CS100", 1),
    ]


def test_lint_did_you_mean_a_rule() -> None:
    r = runner.invoke(app, ["lint", "--explain", "CS1044"])
    assert r.exit_code == 2 and "did you mean 'CS104'?" in r.output


def test_sarif_validates_against_the_sarif_2_1_0_schema(
    misspelt_profile: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(misspelt_profile.parent.parent)
    r = runner.invoke(app, ["lint", "drill", "--format", "sarif"])
    assert r.exit_code == 1
    log = json.loads(r.output)
    schema = json.loads(SARIF_SCHEMA.read_text())
    validator = jsonschema.Draft4Validator(
        schema, format_checker=jsonschema.Draft4Validator.FORMAT_CHECKER
    )
    errors = sorted(validator.iter_errors(log), key=lambda e: list(e.path))
    assert not errors, "\n".join(f"{list(e.path)}: {e.message}" for e in errors)
    (run,) = log["runs"]
    assert [rule["id"] for rule in run["tool"]["driver"]["rules"]] == list(RULES)
    (res,) = run["results"]
    assert res["ruleId"] == "CS100" and res["level"] == "error"
    assert run["tool"]["driver"]["rules"][res["ruleIndex"]]["id"] == "CS100"
    loc = res["locations"][0]["physicalLocation"]
    assert loc["artifactLocation"] == {"uri": "drill/task.yaml", "uriBaseId": "SRCROOT"}
    source = misspelt_profile.read_text().splitlines()[loc["region"]["startLine"] - 1]
    start, end = loc["region"]["startColumn"], loc["region"]["endColumn"]
    assert source[start - 1 : end - 1] == "compliant_insertoin"
    assert "did you mean 'compliant_insertion'?" in res["message"]["text"]
    # a clean run is a valid log too, with no results
    r = runner.invoke(
        app, ["lint", str(Path(__file__).parents[2] / "examples"), "--format", "sarif"]
    )
    clean = json.loads(r.output)
    assert r.exit_code == 0 and not list(validator.iter_errors(clean))
    assert clean["runs"][0]["results"] == []
