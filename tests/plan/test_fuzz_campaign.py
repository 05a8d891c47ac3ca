"""The hostile-input campaign of issue #35 as seeded fuzz classes (fast: CI runs them).

* **plan edits inside the safety envelope**, resealed: an anchor moved so the hand ends
  deep inside a fixed solid (outside its cavities) or below the table, a required
  excess-force guard dropped, the hand opened while a part is held, a tool offset off the
  held part. Every one is refused by the content check, and a sample of them by `verify`
  and `run` with exit 2 before any motion;
* **output links**: a symlink decoy in place of each file every writer writes (run, eval,
  schema, keygen, compile and its signature) is refused with exit 2, its target untouched,
  and the run recorder refuses a decoy planted after the run's checks;
* **absurd-but-valid scenes**: numbers moved to the ends of the bounds table compile to a
  plan that verifies, or are refused with a located message; never exit 3.

``COSTREAM_FUZZ_SEED`` sets the base seed (default 35); a failure names the seed.
"""

from __future__ import annotations

import json
import os
import random
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_plan.io import plan_hash
from costream_runtime.plan_content import content_problems, is_contact_stage, solid_depth
from tests.conftest import EXAMPLES
from tests.plan_builders import plan_dict, to_plan

runner = CliRunner()
SEED = int(os.environ.get("COSTREAM_FUZZ_SEED", "35"))
EXAMPLE_PLANS = ("drill_insertion", "cup_to_plate", "gpu_insertion", "press_button")
N_EDITS = 60


def _reseal(d: dict[str, Any]) -> dict[str, Any]:
    return d | {"plan_sha256": plan_hash(d)}


def _deep_point(obj: Any, rng: random.Random, depth: float = 0.02) -> np.ndarray | None:
    """A world point at least ``depth`` inside a fixed object's solid, off its cavities."""
    g = obj.model_extra["geometry"]
    if g["type"] != "box":
        return None
    half = np.asarray(g["size"], float) / 2
    T = obj.pose.to_se3()
    for _ in range(200):
        p = T @ np.array([rng.uniform(-h, h) for h in half])
        if solid_depth(obj, p) >= depth:
            return p
    return None


def _into_solid(d: dict[str, Any], rng: random.Random) -> bool:
    plan = to_plan(d)
    fixed = [o for o in plan.scene.objects if o.fixed]
    k = rng.randrange(len(plan.stages))
    p = _deep_point(rng.choice(fixed), rng) if fixed else None
    if p is None:
        return False
    s = plan.stages[k]
    last = s.anchor.to_se3() @ np.asarray(s.motion.pos[-1], float)  # the stage's last TCP
    a = d["stages"][k]["anchor"]["pos"]
    d["stages"][k]["anchor"]["pos"] = [float(x) for x in np.asarray(a) + (p - last)]
    return True


def _below_table(d: dict[str, Any], rng: random.Random) -> bool:
    plan = to_plan(d)
    k = rng.randrange(len(plan.stages))
    s = plan.stages[k]
    low = min((s.anchor.to_se3() @ np.asarray(p, float))[2] for p in s.motion.pos)
    d["stages"][k]["anchor"]["pos"][2] -= low + rng.uniform(0.03, 0.3)  # the TCP 3-30 cm under
    return True


def _drop_force_guard(d: dict[str, Any], rng: random.Random) -> bool:
    plan = to_plan(d)
    ks = [k for k, s in enumerate(plan.stages) if is_contact_stage(s)]
    if not ks:
        return False
    s = d["stages"][rng.choice(ks)]
    s["guards"]["failure"] = [g for g in s["guards"]["failure"] if g["type"] != "excess_force"]
    s["recovery"] = [r for r in s["recovery"] if r["on"] != "excess_force"]
    return True


def _open_hand(d: dict[str, Any], rng: random.Random) -> bool:
    ks = [
        k
        for k, s in enumerate(d["stages"])
        if s["held_object"] and s["gripper"]["command"] == "keep"
    ]
    if not ks:
        return False
    d["stages"][rng.choice(ks)]["gripper"] = {"command": "open", "width_m": 0.08, "force_n": 20.0}
    return True


def _tool_offset(d: dict[str, Any], rng: random.Random) -> bool:
    ks = [k for k, s in enumerate(d["stages"]) if s["tool"] != "tcp"]
    if not ks:
        return False
    pos = d["stages"][rng.choice(ks)]["T_tool_tcp"]["pos"]
    pos[rng.randrange(3)] += rng.choice((-1, 1)) * rng.uniform(0.03, 0.1)
    return True


EDITS = (_into_solid, _below_table, _drop_force_guard, _open_hand, _tool_offset)


def _mutants() -> list[tuple[int, str, str, dict[str, Any]]]:
    out = []
    i = 0
    while len(out) < N_EDITS:
        seed = SEED * 1_000_003 + i
        i += 1
        rng = random.Random(seed)
        example = rng.choice(EXAMPLE_PLANS)
        d = plan_dict(example)
        edit = rng.choice(EDITS)
        if edit(d, rng):
            out.append((seed, example, edit.__name__, d))
    return out


def test_unsafe_plan_edits_inside_the_envelope_are_refused(tmp_path: Path) -> None:
    kinds: dict[str, int] = {}
    for n, (seed, example, name, d) in enumerate(_mutants()):
        problems = content_problems(to_plan(d))
        assert problems, f"seed {seed}: {name} on {example} was not refused"
        kinds[name] = kinds.get(name, 0) + 1
        if n % 6 == 0:  # the CLI as an attacker uses it: verify, and run before any motion
            f = tmp_path / f"m{n}.json"
            f.write_text(json.dumps(_reseal(d)), encoding="utf-8")
            cmd = ["verify", str(f)] if n % 12 else ["run", str(f), "--sim", "--quiet"]
            r = runner.invoke(app, cmd)
            assert r.exit_code == 2, f"seed {seed}: {name} on {example}: {r.output}"
            assert "Traceback" not in r.output
    assert len(kinds) == len(EDITS), kinds  # every class exercised


# --- output links -------------------------------------------------------------------------


def _decoy(tmp_path: Path) -> Path:
    target = tmp_path / "decoy.txt"
    target.write_text("precious\n")
    return target


def _assert_untouched(target: Path) -> None:
    assert target.read_text() == "precious\n"


@pytest.fixture(scope="module")
def press_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    f = tmp_path_factory.mktemp("plan") / "press.json"
    assert (
        runner.invoke(
            app, ["compile", str(EXAMPLES / "press_button/task.yaml"), "-o", str(f)]
        ).exit_code
        == 0
    )
    return f


@pytest.mark.parametrize("name", ["log.npz", "events.json", "summary.json"])
def test_run_refuses_a_link_in_its_folder(tmp_path: Path, press_plan: Path, name: str) -> None:
    target = _decoy(tmp_path)
    out = tmp_path / "run"
    out.mkdir()
    (out / name).symlink_to(target)
    r = runner.invoke(app, ["run", str(press_plan), "--sim", "--out", str(out)])
    assert r.exit_code == 2 and "symbolic link" in r.output, r.output
    _assert_untouched(target)


def test_run_refuses_a_linked_folder(tmp_path: Path, press_plan: Path) -> None:
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    r = runner.invoke(app, ["run", str(press_plan), "--sim", "--out", str(tmp_path / "link")])
    assert r.exit_code == 2 and "symbolic link" in r.output, r.output
    assert not list(real.iterdir())


def test_the_recorder_never_writes_through_a_late_link(tmp_path: Path) -> None:
    from costream_plan.safe_io import SafeIOError
    from costream_runtime.recorder import Recorder

    target = _decoy(tmp_path)
    out = tmp_path / "run"
    out.mkdir()
    (out / "events.json").symlink_to(target)  # planted after the run's checks
    with pytest.raises(SafeIOError, match="symbolic link"):
        Recorder(capacity=4).write(out, [], {"ok": True})
    _assert_untouched(target)


@pytest.mark.parametrize("name", ["trials.jsonl", "table.md", "table.json"])
def test_eval_refuses_a_link_in_its_folder(tmp_path: Path, name: str) -> None:
    target = _decoy(tmp_path)
    out = tmp_path / "ev"
    out.mkdir()
    (out / name).symlink_to(target)
    r = runner.invoke(
        app, ["eval", str(EXAMPLES / "press_button"), "--trials", "1", "--out", str(out)]
    )
    assert r.exit_code == 2 and "symbolic link" in r.output, r.output
    _assert_untouched(target)


@pytest.mark.parametrize("out", ["file", "/dev/null", "/proc/costream-x", "link"])
def test_eval_out_onto_a_non_folder_is_exit_2(tmp_path: Path, out: str) -> None:
    if out == "file":
        out = str(_decoy(tmp_path))
    elif out == "link":
        (tmp_path / "link").symlink_to(tmp_path)
        out = str(tmp_path / "link")
    r = runner.invoke(app, ["eval", str(EXAMPLES / "press_button"), "--trials", "1", "--out", out])
    assert r.exit_code == 2 and "--out" in r.output, r.output


def test_eval_trials_are_bounded_before_work() -> None:
    r = runner.invoke(app, ["eval", str(EXAMPLES / "press_button"), "--trials", str(2**70)])
    assert r.exit_code == 2 and "--trials" in r.output, r.output


def test_schema_refuses_links(tmp_path: Path) -> None:
    target = _decoy(tmp_path)
    d = tmp_path / "schemas"
    d.mkdir()
    (d / "task.schema.json").symlink_to(target)
    r = runner.invoke(app, ["schema", "task", "--out-dir", str(d)])
    assert r.exit_code == 2 and "symbolic link" in r.output, r.output
    _assert_untouched(target)
    (tmp_path / "dlink").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    r = runner.invoke(app, ["schema", "task", "--out-dir", str(tmp_path / "dlink")])
    assert r.exit_code == 2, r.output
    assert not (tmp_path / "elsewhere").exists()


def test_keygen_refuses_links_missing_and_read_only_folders_and_long_names(tmp_path: Path) -> None:
    target = _decoy(tmp_path)
    (tmp_path / "k.pub").symlink_to(target)
    assert runner.invoke(app, ["keygen", str(tmp_path / "k")]).exit_code == 2
    _assert_untouched(target)
    assert not (tmp_path / "k").exists()
    r = runner.invoke(app, ["keygen", str(tmp_path / "missing" / "k")])
    assert r.exit_code == 2 and "does not exist" in r.output, r.output
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    r = runner.invoke(app, ["keygen", str(ro / "k")])
    assert r.exit_code == 2 and "not writable" in r.output, r.output
    r = runner.invoke(app, ["keygen", str(tmp_path / ("k" * 300))])
    assert r.exit_code == 2 and len(r.output) < 400, r.output  # the name shortened


def test_compile_writes_nothing_when_its_signature_cannot_be(tmp_path: Path) -> None:
    key = tmp_path / "key"
    assert runner.invoke(app, ["keygen", str(key)]).exit_code == 0
    out = tmp_path / "out.json"
    (tmp_path / "out.json.sig").mkdir()
    task = str(EXAMPLES / "press_button/task.yaml")
    r = runner.invoke(app, ["compile", task, "--sign", str(key), "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert not out.exists()
    target = _decoy(tmp_path)
    out.symlink_to(target)
    assert runner.invoke(app, ["compile", task, "-o", str(out)]).exit_code == 2
    _assert_untouched(target)


# --- absurd but valid scenes --------------------------------------------------------------

#: (scene-path test, the ends of the bounds table it may take)
_EXTREMES: list[tuple[str, tuple[float, ...]]] = [
    ("mass", (1e-4, 3.0, 3.01, 20.0)),
    ("size", (1e-4, 0.3, 2.0)),
    ("radius", (1e-4, 0.05, 2.0)),
    ("height", (1e-4, 2.0)),
    ("diameter", (1e-4, 0.0072, 2.0)),
    ("depth", (1e-4, 2.0)),
    ("stiffness", (1e-3, 1e6)),
    ("travel", (1e-4, 1.0)),
    ("force_n", (0.01, 70.0)),
    ("pos", (-3.0, 0.0, 3.0)),
]


def _numbers(node: Any, path: tuple = ()) -> list[tuple[tuple, Any]]:
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _numbers(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _numbers(v, (*path, i))
    elif isinstance(node, int | float) and not isinstance(node, bool):
        out.append((path, node))
    return out


def _absurd_scene(scene: dict[str, Any], rng: random.Random) -> str:
    key, values = rng.choice(_EXTREMES)
    spots = [p for p, _ in _numbers(scene) if key in p[-2:] and "robot" not in p]
    if not spots:
        return "none"
    path = rng.choice(spots)
    node: Any = scene
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = rng.choice(values)
    return ".".join(map(str, path))


@pytest.mark.parametrize("n", range(8))
def test_absurd_but_valid_scenes_compile_and_verify_or_are_refused_located(
    tmp_path: Path, n: int
) -> None:
    seed = SEED * 7919 + n
    rng = random.Random(seed)
    example = ("drill_insertion", "press_button")[n % 2]
    d = tmp_path / example
    shutil.copytree(EXAMPLES / example, d)
    scene_file = d / "scene.yaml" if (d / "scene.yaml").is_file() else d / "task.yaml"
    doc = yaml.safe_load(scene_file.read_text())
    scene = doc if scene_file.name == "scene.yaml" else doc["scene"]
    what = [_absurd_scene(scene, rng) for _ in range(2)]
    scene_file.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = d / "plan.json"
    r = runner.invoke(app, ["compile", str(d / "task.yaml"), "-o", str(out)])
    assert r.exit_code in (0, 2), f"seed {seed} ({what}): {r.output}"
    if r.exit_code == 2:
        assert ".yaml:" in r.output, f"seed {seed} ({what}): not located: {r.output}"
        assert not out.exists()
    else:
        v = runner.invoke(app, ["verify", str(out)])
        assert v.exit_code == 0, f"seed {seed} ({what}): compiled but refused: {v.output}"
