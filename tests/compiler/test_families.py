"""Task families (issue #29): the shipped descriptions load, impossible ranges are refused
with a located message and nothing written, the generator is deterministic, and every
generated folder lints and compiles like a hand-written one (or is reported refused with the
compiler's reason)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from tests.conftest import REPO

runner = CliRunner()
FAMILIES = REPO / "families"
INSERTION = (FAMILIES / "insertion.yaml").read_text()


def _family(tmp_path: Path, text: str, name: str = "bad.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _line_of(text: str, needle: str) -> int:
    return next(n for n, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize("name", ["insertion", "placement", "pressing"])
def test_shipped_families_load(name):
    from costream_compiler.families.schema import load_family

    assert load_family(FAMILIES / f"{name}.yaml").family == name


@pytest.mark.parametrize(
    ("old", "new", "field", "words"),
    [
        # a clearance below zero: the part is wider than its cavity
        ("clearance_m: [0.00005, 0.0005]", "clearance_m: [-0.0001, 0.0005]",
         "cavity.clearance_m", "below zero"),
        # heavier than the Panda's 3 kg payload
        ("mass_kg: [0.02, 0.08]", "mass_kg: [0.02, 3.5]", "part.mass_kg", "3 kg payload"),
        # min > max
        ("length_m: [0.06, 0.08]", "length_m: [0.08, 0.06]", "part.length_m",
         "minimum is above the maximum"),
        # wider than the gripper's 80 mm opening
        ("width_m: [0.006, 0.012]", "width_m: [0.006, 0.09]", "part.width_m", "80 mm opening"),
        # out of the arm's reach
        ("x_m: [0.42, 0.6]", "x_m: [0.42, 0.95]", "fixture.x_m", "reach"),
        # an unknown choice, with the valid ones listed
        ("vertical: 2,", "vertikal: 2,", "cavity.axis", "vertical"),
    ],
)  # fmt: skip
def test_impossible_ranges_are_refused_located_before_any_work(tmp_path, old, new, field, words):
    assert old in INSERTION
    text = INSERTION.replace(old, new)
    fam = _family(tmp_path, text)
    out = tmp_path / "set"
    res = runner.invoke(app, ["family", "generate", str(fam), "--tasks", "2", "-o", str(out)])
    assert res.exit_code == 2, res.output
    line = _line_of(text, new.split(":")[0].strip() if field != "cavity.axis" else "axis:")
    m = re.search(rf"{re.escape(str(fam))}:(\d+):(\d+): {re.escape(field)}", res.output)
    assert m, res.output
    assert int(m.group(1)) == line, res.output
    assert words in res.output
    assert not out.exists()


def test_an_unknown_family_kind_lists_the_valid_ones(tmp_path):
    fam = _family(tmp_path, INSERTION.replace("family: insertion", "family: insertoin"))
    res = runner.invoke(app, ["family", "generate", str(fam), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "family: unknown family 'insertoin'" in res.output
    assert "did you mean 'insertion'" in res.output


def test_generation_is_deterministic_per_seed_and_prefix_stable(tmp_path):
    from costream_compiler.families.generate import draw_variants

    _, a = draw_variants(FAMILIES / "insertion.yaml", 7, 5)
    _, b = draw_variants(FAMILIES / "insertion.yaml", 7, 8)
    _, c = draw_variants(FAMILIES / "insertion.yaml", 8, 5)
    assert [v.files for v in a] == [v.files for v in b[:5]]
    assert [v.files for v in a] != [v.files for v in c]
    for seed_dir in ("one", "two"):
        res = runner.invoke(
            app, ["family", "generate", "insertion", "--seed", "7", "--tasks", "3",
                  "-o", str(tmp_path / seed_dir)],
        )  # fmt: skip
        assert res.exit_code == 0, res.output
    files = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*.yaml"))
    assert len(files) == 6
    for f in files:
        assert (tmp_path / "one" / f).read_bytes() == (tmp_path / "two" / f).read_bytes()


def _spanning_set(tmp_path: Path) -> tuple[Path, dict]:
    """A 12-variant set drawn so that every class value of the insertion family occurs."""
    from costream_compiler.families.generate import generate_set

    out = tmp_path / "set"
    manifest = json.loads(generate_set(FAMILIES / "insertion.yaml", 3, 12, out).read_text())
    return out, manifest


#: lint's findings for what the compiler refuses (a drawn variant may be refused, with why)
COMPILE_REFUSALS = {"CS115", "CS116"}


def test_a_small_set_spans_the_classes_and_every_folder_lints_and_compiles(tmp_path):
    """Lint runs the compiler on each folder: a variant either lints clean, as a hand-written
    task does, or is refused by the compiler with a located reason."""
    from costream_compiler.loader import load_task

    out, manifest = _spanning_set(tmp_path)
    labels = [v["labels"] for v in manifest["variants"]]
    seen = {k: {lab[k] for lab in labels} for k in manifest["classes"]}
    assert seen["shape"] == {"cylinder", "square_box", "rect_box", "plug"}
    assert seen["axis"] == {"vertical", "tilted", "horizontal"}
    assert seen["pickup"] == {"holder", "table"}
    assert seen["geometry_source"] == {"calibrated_fixture", "template", "estimated"}
    assert "sharp" in seen["chamfer"] and len(seen["chamfer"]) >= 2
    assert len(seen["clearance"]) >= 2
    tasks = [out / v["path"] for v in manifest["variants"]]
    for v, task in zip(manifest["variants"], tasks, strict=True):
        text = task.read_text() + (task.parent / "scene.yaml").read_text()
        assert "template:\n  name: peg_insertion" in text
        assert v["task"] not in text  # no task-name hints in the files
        load_task(task)
    res = runner.invoke(app, ["lint", "--format", "json", *map(str, tasks)])
    report = json.loads(res.output)
    other = [f for f in report["findings"] if f["rule"] not in COMPILE_REFUSALS]
    assert not other, json.dumps(other, indent=1)
    refused = {f["file"] for f in report["findings"]}
    assert all(f["line"] and f["message"] for f in report["findings"])
    assert len(tasks) - len(refused) >= 8, "most of a drawn set compiles"


def test_eval_family_end_to_end_one_task_one_trial(tmp_path):
    out = tmp_path / "ev"
    res = runner.invoke(
        app, ["eval", "--family", "insertion", "--tasks", "1", "--trials", "1", "--seed", "0",
              "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    table = json.loads((out / "family_table.json").read_text())
    assert table["seed_use"] == "debug"
    rows = {(r["class"], r["value"]): r for r in table["rows"]}
    assert rows[("all", "all")]["full"]["trials"] == 1
    assert {c for c, _ in rows} == {"all", "shape", "chamfer", "clearance", "axis",
                                    "geometry_source", "pickup"}  # fmt: skip
    assert (out / "tasks" / "family.json").is_file()
    assert "| class | value | variants | refused | full |" in (out / "family_table.md").read_text()


def test_a_refused_variant_is_counted_as_refused_not_dropped(tmp_path):
    from costream_compiler.families.evaluate import class_table, compile_variants

    out, manifest = _spanning_set(tmp_path)
    # break one variant the way a drawn task can fail to compile: the cavity left out
    v0 = manifest["variants"][0]
    scene = out / v0["task"] / "scene.yaml"
    scene.write_text(scene.read_text().replace("id: cavity", "id: hole"))
    fs = compile_variants(out, {**manifest, "variants": manifest["variants"][:2]})
    assert list(fs.refused) == [v0["task"]]
    assert "cavity" in fs.refused[v0["task"]]
    table = class_table(fs, [], ["full"], trials=3)
    everything = table["rows"][0]
    assert everything["refused"] == 1
    assert everything["full"]["trials"] == 3 and everything["full"]["failures"] == {"refused": 3}


def test_class_table_counts_a_diverged_trial_as_a_failure():
    from costream_compiler.families.evaluate import (
        FamilySet,
        class_table,
        class_table_html,
        class_table_markdown,
    )

    manifest = {
        "family": "insertion", "seed": 5, "seed_use": "debug", "tasks": 2,
        "classes": ["axis"],
        "variants": [{"task": "a", "labels": {"axis": "vertical"}},
                     {"task": "b", "labels": {"axis": "horizontal"}}],
    }  # fmt: skip
    recs = [
        {"task": "a", "condition": "full", "seed": 0, "success": True, "sim_unstable": False},
        {"task": "a", "condition": "full", "seed": 1, "success": False, "sim_unstable": False,
         "failed_stage": "insert", "failure_reason": "safe_stop: no_progress = 2.5"},
        {"task": "b", "condition": "full", "seed": 0, "success": True, "sim_unstable": True},
    ]  # fmt: skip
    table = class_table(FamilySet(manifest), recs, ["full"], trials=2)
    rows = {(r["class"], r["value"]): r["full"] for r in table["rows"]}
    assert (rows[("all", "all")]["successes"], rows[("all", "all")]["trials"]) == (1, 3)
    assert rows[("axis", "horizontal")]["failures"] == {"diverged": 1}
    assert rows[("axis", "vertical")]["failures"] == {"insert (no_progress)": 1}
    assert "0/1 [0.00, 0.79] (1 diverged)" in class_table_markdown(table)
    page = class_table_html(table)  # the section `eval --family --html` puts in report.html
    assert "By class: family insertion, seed 5 (debug)" in page and "diverged: 1" in page


def test_eval_family_resume_keeps_a_set_this_seed_drew_and_refuses_another(tmp_path):
    from costream_compiler.families.evaluate import generate_into

    fam = FAMILIES / "pressing.yaml"  # its variants compile fastest
    first = generate_into(fam, 4, 1, tmp_path, resume=False)
    grown = generate_into(fam, 4, 2, tmp_path, resume=True)  # the same variant 0, one more
    assert [v["task"] for v in grown.manifest["variants"]] == ["pressing_0000", "pressing_0001"]
    assert grown.manifest["variants"][0] == first.manifest["variants"][0]
    with pytest.raises(ValueError, match="drawn otherwise"):
        generate_into(fam, 5, 2, tmp_path, resume=True)
    scene = tmp_path / "tasks" / "pressing_0001" / "scene.yaml"
    scene.write_text(scene.read_text().replace("stiffness:", "stiffness: 1"))
    with pytest.raises(ValueError, match="drawn otherwise"):
        generate_into(fam, 4, 2, tmp_path, resume=True)
    assert generate_into(fam, 5, 1, tmp_path, resume=False).manifest["seed"] == 5


def test_a_template_that_does_not_take_what_the_generator_writes_is_refused(tmp_path):
    text = INSERTION.replace("template: peg_insertion", "template: pick_place")
    fam = _family(tmp_path, text)
    res = runner.invoke(app, ["family", "generate", str(fam), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    line = _line_of(text, "template: pick_place")
    assert f"{fam}:{line}:11: template: template 'pick_place' takes no depth_m" in res.output
    fam = _family(tmp_path, INSERTION.replace("template: peg_insertion", "template: peg_insert"))
    res = runner.invoke(app, ["family", "generate", str(fam), "-o", str(tmp_path / "o")])
    assert "unknown template 'peg_insert'" in res.output and "peg_insertion" in res.output
