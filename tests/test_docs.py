"""The documentation site: its tutorial works as written, its generated pages cover what they
are generated from, and ``mkdocs build --strict`` passes.

The tutorial (docs/tutorial/index.md) is followed here as a newcomer would: ``costream lint``,
``costream compile`` and ``costream run --sim`` on the YAML files the page shows
(docs/tutorial/*.yaml), in the real compiler and simulator, and the run folder read for the
world's verdict. One simulated run (~23 s simulated, a few seconds of wall time).
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from tests.conftest import REPO

DOCS = REPO / "docs"
TUTORIAL = DOCS / "tutorial"
runner = CliRunner()


def _gen_ref():
    spec = importlib.util.spec_from_file_location("gen_ref", DOCS / "gen_ref.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tutorial_page_shows_its_files() -> None:
    """The page includes the YAML files the test runs (snippets), not a copy of them."""
    page = (TUTORIAL / "index.md").read_text()
    for name in ("scene.yaml", "task.yaml"):
        assert f'--8<-- "tutorial/{name}"' in page
    for cmd in ("costream lint", "costream compile", "costream run"):
        assert cmd in page


@pytest.mark.slow
def test_tutorial_lints_compiles_and_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    task = TUTORIAL / "task.yaml"
    monkeypatch.chdir(tmp_path)  # compile without -o writes runs/ here, as the page says
    r = runner.invoke(app, ["lint", str(task)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["compile", str(task)])
    assert r.exit_code == 0, r.output
    plan = tmp_path / "runs" / "tutorial.plan.json"
    assert plan.is_file()
    out = tmp_path / "runs" / "tutorial"
    r = runner.invoke(app, ["run", str(plan), "--sim", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "SUCCESS" in r.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task_success"] is True
    assert summary["stages_done"] == summary["stages_total"] == 7
    (check,) = summary["world"]["checks"]
    assert check["object"] == "peg" and check["target"] == "block.bore"
    assert check["in_place"]["ok"] and abs(check["in_place"]["depth_m"] - 0.02) < 0.001


def test_generated_pages_cover_their_sources() -> None:
    from costream_compiler.json_schemas import schema_dict
    from costream_compiler.lint.rules import RULES
    from costream_compiler.templates import available_templates, template_info

    pages = _gen_ref().generated_pages()
    assert set(pages) == {
        "reference/task.md",
        "reference/scene.md",
        "reference/templates.md",
        "reference/cli.md",
        "reference/lint-rules.md",
    }
    for name in ("task", "scene"):
        page, schema = pages[f"reference/{name}.md"], schema_dict(name)
        for prop in schema["properties"]:
            assert f"| `{prop}` |" in page
    scene = pages["reference/scene.md"]
    affordance = schema_dict("scene")["$defs"]["Affordance"]["properties"]
    # every field of a definition is a row of its table, with its description
    section = scene.split("### `Affordance`")[1].split("\n### ")[0]
    for prop, p in affordance.items():
        row = next(line for line in section.splitlines() if line.startswith(f"| `{prop}` |"))
        if p.get("description"):
            text = " ".join(p["description"].split())[:40]
            assert text.replace("<", "&lt;").replace(">", "&gt;") in row
    templates = pages["reference/templates.md"]
    for t in available_templates():
        assert f"## {t}" in templates
        for p in template_info(t).params:
            assert f"| `{p}` |" in templates
    for rule in RULES:
        assert f"## {rule}" in pages["reference/lint-rules.md"]
    for cmd in ("compile", "run", "lint", "eval", "report", "verify"):
        assert f"## costream {cmd}" in pages["reference/cli.md"]
    assert "<code>--sim</code>" in pages["reference/cli.md"]
    # every relative link in a generated page points at a page or an anchor that exists
    for text in pages.values():
        for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
            assert (
                target.startswith("http")
                or (DOCS / "reference" / target).exists()
                or (f"reference/{target}" in pages)
            ), target


@pytest.mark.slow
def test_site_builds_strict(tmp_path: Path) -> None:
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        cwd=REPO,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    for page in ("tutorial", "reference/task", "reference/cli", "reference/templates"):
        assert (tmp_path / "site" / page / "index.html").is_file()
    tutorial = (tmp_path / "site" / "tutorial" / "index.html").read_text()
    assert "peg_insertion" in tutorial and "block.bore" in tutorial


def test_readme_shows_the_tutorial_files_and_stays_short() -> None:
    """The README's annotated task and scene are the tutorial's files (which the test above
    runs), so the README's example cannot drift from one that works; and it stays short."""
    import yaml

    readme = (REPO / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    blocks = [yaml.safe_load(b) for b in re.findall(r"```yaml\n(.*?)```", readme, re.DOTALL)]
    scene = yaml.safe_load((TUTORIAL / "scene.yaml").read_text())
    task = yaml.safe_load((TUTORIAL / "task.yaml").read_text())
    assert blocks == [scene, task]
    for cmd in ("make demo", "make test"):
        assert f"\n{cmd}    #" in readme
    for target in re.findall(r"\]\(([^)#]+)\)", readme):  # the README's links into docs/
        assert target.startswith("http") or (REPO / target).exists(), target


def test_every_spec_field_has_a_description() -> None:
    """The task and scene references are only as good as the models' descriptions."""
    from costream_compiler.json_schemas import schema_dict

    for name in ("task", "scene", "stage"):
        s = schema_dict(name)
        missing = [
            f"{d}.{f}"
            for d, defn in [("<root>", s), *s.get("$defs", {}).items()]
            for f, p in (defn.get("properties") or {}).items()
            if not p.get("description")
        ]
        assert not missing, f"{name}: fields without a description: {missing}"


def test_conventions_page_quotes_the_calibration() -> None:
    """The numbers the conventions page states are the Panda calibration's."""
    import yaml

    page = (DOCS / "conventions.md").read_text()
    cal = yaml.safe_load((REPO / "profiles" / "platforms" / "franka_panda.yaml").read_text())

    def find(d, key):
        if isinstance(d, dict):
            for k, v in d.items():
                if k == key:
                    return v
                if (r := find(v, key)) is not None:
                    return r
        return None

    assert f"{find(cal, 'tcp_offset_m'):g} m from the flange" in page
    assert f"hand opens to {find(cal, 'gripper_max_width_m') * 1000:g} mm" in page
    assert f"the calibration's {find(cal, 'grasp_force_n'):g} N" in page
