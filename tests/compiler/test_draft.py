"""`costream draft` against a stub OpenAI-compatible server replaying recorded replies.

The real loader, lint, compiler and plan verification run on the drill insertion
example's scene (copied to a temporary folder: the draft writes its candidates and the
task file beside the scene). Each reply path: a correct task, a wrong profile ID then the
fix, an unreachable pose, prose instead of YAML, a draft that never converges, a server
that rejects ``response_format``; and the bounds, the files kept, the key kept out of them.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.prompt import render_prompt
from tests.compiler.llm_stub import StubServer

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "drill_insertion"
INSTRUCTION = "Insert the drill bit into the hole in the fixture."
KEY = "sk-test-0123456789-not-a-real-key"

TEMPLATED = """instruction: Insert the drill bit into the hole in the fixture.
platform: franka_panda
scene: scene.yaml
template:
  name: peg_insertion
  params: {object: drill_bit, grasp: drill_bit.shank, tool: drill_bit.tip, target: fixture.bore,
           depth_m: 0.02%s}
"""
CORRECT = "Here is the task file:\n\n```yaml\n" + TEMPLATED % "" + "```\n"
UNREACHABLE = TEMPLATED % ", standoff_m: 0.6"  # the approach 60 cm above the bore
PROSE = "I would grasp the drill bit by its shank and then push it into the bore, gently."
WRITTEN_OUT = (EXAMPLE / "task.yaml").read_text(encoding="utf-8")
WRONG_PROFILE = WRITTEN_OUT.replace(
    "controller_profile: compliant_insertion", "controller_profile: compliant_insert"
)


@pytest.fixture
def scene(tmp_path: Path) -> Path:
    folder = tmp_path / "cell"
    folder.mkdir()
    shutil.copy(EXAMPLE / "scene.yaml", folder / "scene.yaml")
    return folder / "scene.yaml"


@pytest.fixture(autouse=True)
def _key(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COSTREAM_LLM_API_KEY", KEY)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.delenv("COSTREAM_LLM_MODEL", raising=False)
    monkeypatch.delenv("COSTREAM_LLM_BASE_URL", raising=False)


def _draft(stub: StubServer, scene: Path, run: Path, *extra: str):  # type: ignore[no-untyped-def]
    args = ["draft", INSTRUCTION, "--scene", str(scene), "--model", "stub-model"]
    args += ["--base-url", stub.base_url, "--run-dir", str(run), *extra]
    return CliRunner().invoke(app, args)


def _summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def _no_key_in(folder: Path) -> None:
    for f in folder.rglob("*"):
        if f.is_file():
            assert KEY not in f.read_text(encoding="utf-8", errors="replace"), f


def test_correct_reply_compiles_in_one_round(scene: Path, tmp_path: Path) -> None:
    run, out = tmp_path / "run", scene.parent / "task.yaml"
    with StubServer([CORRECT]) as stub:
        r = _draft(stub, scene, run, "-o", str(out))
    assert r.exit_code == 0, r.output
    assert out.read_text() == TEMPLATED % ""  # the fenced block, without the prose
    s = _summary(run)
    assert s["converged"] and s["stop_reason"] == "ok" and len(s["rounds"]) == 1
    assert s["plan_sha256"] and (run / "round-01.plan.json").is_file()
    # one prompt: what `costream prompt` prints is what the model was sent
    assert stub.requests[0]["messages"][0]["content"] == render_prompt(INSTRUCTION, scene)
    response_format = stub.requests[0]["response_format"]
    assert response_format["type"] == "json_schema"
    schema = response_format["json_schema"]["schema"]
    assert schema["properties"]["scene"] == {"type": "string", "enum": ["scene.yaml"]}
    assert schema["$id"].endswith("task.schema.json")
    assert stub.authorization == [f"Bearer {KEY}"]  # the key from the environment, sent
    _no_key_in(run)
    assert sorted(p.name for p in scene.parent.iterdir()) == ["scene.yaml", "task.yaml"]
    assert "about" in r.output and "tokens (characters / 4)" in r.output


def test_wrong_profile_id_is_fixed_in_the_second_round(scene: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    with StubServer([WRONG_PROFILE, WRITTEN_OUT]) as stub:
        r = _draft(stub, scene, run)
    assert r.exit_code == 0, r.output
    assert r.stdout == WRITTEN_OUT  # no -o: the task file on stdout
    diag = json.loads((run / "round-01.diagnostics.json").read_text())
    assert diag["ok"] is False and diag["failed_at"] == "load"
    (d,) = diag["diagnostics"]
    assert d["path"] == "stages[4].execution.controller_profile"
    assert (
        d["file"] == "task.yaml"
        and d["line"]
        == WRONG_PROFILE.splitlines().index("      controller_profile: compliant_insert") + 1
    )
    assert "compliant_insertion" in d["choices"] and d["suggestion"] == "compliant_insertion"
    # the diagnostics went back to the model, after its own answer
    second = stub.requests[1]["messages"]
    assert [m["role"] for m in second] == ["user", "assistant", "user"]
    assert second[1]["content"] == WRONG_PROFILE
    assert '"suggestion": "compliant_insertion"' in second[2]["content"]
    assert [x["stage"] for x in _summary(run)["rounds"]] == ["load", "ok"]
    for n in (1, 2):
        for kind in ("reply.txt", "task.yaml", "diagnostics.json"):
            assert (run / f"round-0{n}.{kind}").is_file()
    assert not (run / "round-01.plan.json").exists() and (run / "round-02.plan.json").exists()


def test_unreachable_pose_is_a_located_compile_diagnostic(scene: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    with StubServer([UNREACHABLE, CORRECT]) as stub:
        r = _draft(stub, scene, run)
    assert r.exit_code == 0, r.output
    (d,) = json.loads((run / "round-01.diagnostics.json").read_text())["diagnostics"]
    assert d["rule"] == "unreachable" and "cannot reach" in d["message"]
    assert "task.yaml" in d["file"] and ".costream-draft" not in json.dumps(d)
    assert "cannot reach" in stub.requests[1]["messages"][2]["content"]


def test_prose_is_a_diagnostic_not_a_crash(scene: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    as_json = json.dumps(
        {
            "instruction": INSTRUCTION,
            "platform": "franka_panda",
            "scene": "scene.yaml",
            "template": {
                "name": "peg_insertion",
                "params": {
                    "object": "drill_bit",
                    "grasp": "drill_bit.shank",
                    "tool": "drill_bit.tip",
                    "target": "fixture.bore",
                    "depth_m": 0.02,
                },
            },
        },
        indent="\t",  # JSON that YAML refuses as it is (tabs)
    )
    with StubServer([PROSE, as_json]) as stub:
        r = _draft(stub, scene, run)
    assert r.exit_code == 0, r.output
    (d,) = json.loads((run / "round-01.diagnostics.json").read_text())["diagnostics"]
    assert d["rule"] == "not-a-task" and "not a task file" in d["message"]
    assert not (run / "round-01.task.yaml").exists()  # nothing taken from prose
    assert json.loads((run / "round-02.task.yaml").read_text())["scene"] == "scene.yaml"
    assert len(stub.requests) == 2


def test_never_converges_stops_after_the_rounds(scene: Path, tmp_path: Path) -> None:
    run, out = tmp_path / "run", scene.parent / "task.yaml"
    with StubServer([WRONG_PROFILE]) as stub:
        r = _draft(stub, scene, run, "--max-rounds", "3", "-o", str(out))
    assert r.exit_code == 1
    assert len(stub.requests) == 3 and not out.exists()  # nothing written on failure
    s = _summary(run)
    assert not s["converged"] and s["stop_reason"] == "rounds" and len(s["rounds"]) == 3
    assert "controller_profile" in r.output and "valid choices:" in r.output  # last diagnostics
    assert "after 3 round(s)" in r.output and str(run) in r.output
    lines = (run / "transcript.jsonl").read_text().splitlines()
    roles = [json.loads(ln).get("role") for ln in lines]
    assert roles.count("assistant") == 3 and roles.count("user") == 3
    _no_key_in(run)


def test_server_rejecting_response_format_gets_plain_text(scene: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    with StubServer([WRONG_PROFILE, CORRECT], reject_response_format=True) as stub:
        r = _draft(stub, scene, run)
    assert r.exit_code == 0, r.output
    assert stub.rejected == 1  # asked once with the schema, then plain text for every round
    assert all("response_format" not in q for q in stub.requests) and len(stub.requests) == 2
    assert [x["structured"] for x in _summary(run)["rounds"]] == [False, False]


def test_token_budget_stops_the_rounds(scene: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    with StubServer([WRONG_PROFILE]) as stub:  # each answer: 1100 tokens by its usage
        r = _draft(stub, scene, run, "--max-tokens", "2000")
    assert r.exit_code == 1 and len(stub.requests) == 2
    assert _summary(run)["stop_reason"] == "tokens" and "tokens limit" in r.output


def test_time_budget_stops_the_rounds(scene: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    with StubServer([WRONG_PROFILE], delay_s=1.1) as stub:  # past --timeout after one answer
        r = _draft(stub, scene, run, "--timeout", "1")
    assert r.exit_code == 1 and len(stub.requests) == 1
    assert _summary(run)["stop_reason"] == "time" and "time limit" in r.output


def test_a_cut_off_reply_is_named_as_such(scene: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    with StubServer([CORRECT[:60]], finish_reason="length") as stub:
        r = _draft(stub, scene, run, "--max-rounds", "1")
    assert r.exit_code == 1 and len(stub.requests) == 1
    diags = json.loads((run / "round-01.diagnostics.json").read_text())["diagnostics"]
    assert diags[0]["rule"] == "reply-truncated" and len(diags) == 2


def test_help() -> None:
    r = CliRunner().invoke(app, ["draft", "--help"])
    assert r.exit_code == 0
    for opt in ("--scene", "--model", "--base-url", "--max-rounds", "--output", "--run-dir"):
        assert opt in r.output


@pytest.mark.parametrize(
    ("reply", "rule"),
    [
        (
            TEMPLATED.replace("scene: scene.yaml", "scene: ../elsewhere/scene.yaml") % "",
            "scene-file",
        ),
        (
            WRITTEN_OUT.replace(
                "{standoff_m: 0.06}", "{standoff_m: 0.06, track_file: /etc/passwd}"
            ),
            "path-escape",
        ),
        (WRITTEN_OUT.replace("speed: slow", "speed: slow\n      speed: fast"), "duplicate-key"),
    ],
)
def test_only_the_given_scene_file_is_named(
    scene: Path, tmp_path: Path, reply: str, rule: str
) -> None:
    run = tmp_path / "run"
    with StubServer([reply]) as stub:
        r = _draft(stub, scene, run, "--max-rounds", "1")
    assert r.exit_code == 1
    (d,) = json.loads((run / "round-01.diagnostics.json").read_text())["diagnostics"]
    assert d["rule"] == rule and len(stub.requests) == 1


def test_bad_inputs_exit_2_before_asking(scene: Path, tmp_path: Path) -> None:
    with StubServer([CORRECT]) as stub:
        r = _draft(stub, scene, tmp_path / "r1", "-o", str(tmp_path / "task.yaml"))
        assert r.exit_code == 2 and "scene's folder" in r.output
        r = _draft(stub, scene, tmp_path / "r2", "-o", str(scene))
        assert r.exit_code == 2 and "scene file" in r.output
        r = _draft(stub, tmp_path / "missing.yaml", tmp_path / "r3")
        assert r.exit_code == 2
        assert stub.requests == [] and stub.authorization == []
    r = CliRunner().invoke(app, ["draft", INSTRUCTION, "--scene", str(scene)])
    assert r.exit_code == 2 and "--model" in r.output
    assert not any((tmp_path / n).exists() for n in ("r1", "r2", "r3"))


def test_unreachable_server_is_a_clear_error(scene: Path, tmp_path: Path) -> None:
    with StubServer([CORRECT]) as stub:
        url = stub.base_url
    args = ["draft", INSTRUCTION, "--scene", str(scene), "--model", "m", "--base-url", url]
    r = CliRunner().invoke(app, [*args, "--run-dir", str(tmp_path / "run")])
    assert r.exit_code == 2 and "cannot reach the model" in r.output
    assert _summary(tmp_path / "run")["stop_reason"] == "model"


@pytest.mark.parametrize(
    ("reply", "taken"),
    [
        ("```yaml\na: 1\ninstruction: x\n```", "a: 1\ninstruction: x\n"),
        ('Sure.\n~~~json\n{"instruction": "x"}\n~~~\nDone.', '{"instruction": "x"}\n'),
        ("instruction: x\nscene: s.yaml\n", "instruction: x\nscene: s.yaml\n"),
    ],
)
def test_reply_text_with_or_without_a_fence(reply: str, taken: str) -> None:
    from costream_compiler.draft.reply import extract_text

    assert extract_text(reply, "task.yaml")[0] == taken


def test_reply_refusals_are_diagnostics() -> None:
    from costream_compiler.draft.reply import parse_reply
    from costream_compiler.errors import InputError

    cases = {
        "```yaml\ninstruction: a\n```\n```yaml\ninstruction: b\n```": "2 code blocks",
        "": "empty",
        "- instruction: x\n": "not a task file",
        "instruction: x\nscene: {objects: []}\n": "inline scene",
        "a: &a [*a]\n": "",  # the safe loader's refusal, located
    }
    for reply, words in cases.items():
        with pytest.raises(InputError) as e:
            parse_reply(reply, "scene.yaml")
        assert words in str(e.value), (reply, str(e.value))


def test_default_run_folder_is_under_the_ignored_runs(
    scene: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Transcripts (the prompt holds the scene, the replies the model's words) go to runs/,
    which git ignores: none ends up in the repository by default."""
    monkeypatch.chdir(tmp_path)
    with StubServer([CORRECT]) as stub:
        args = ["draft", INSTRUCTION, "--scene", str(scene), "--model", "m"]
        r = CliRunner().invoke(app, [*args, "--base-url", stub.base_url])
    assert r.exit_code == 0, r.output
    (run,) = (tmp_path / "runs").iterdir()
    assert run.name.startswith("draft-") and (run / "transcript.jsonl").is_file()
    ignored = (ROOT / ".gitignore").read_text().split()
    assert "runs/" in ignored
