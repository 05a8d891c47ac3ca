"""Ed25519 plan signatures: `keygen`, `compile --sign`, `verify/run --require-signature`."""

from __future__ import annotations

import json
import stat
from pathlib import Path

from typer.testing import CliRunner

from costream_compiler.cli import app
from tests.conftest import EXAMPLES

runner = CliRunner()
TASK = EXAMPLES / "press_button" / "task.yaml"


def _ok(args: list[str]) -> str:
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    return r.output


def _refused(args: list[str], phrase: str) -> None:
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert phrase in r.output and "Traceback" not in r.output, r.output


def test_signed_plan_verifies_and_every_mismatch_is_refused(tmp_path: Path) -> None:
    lab, other = tmp_path / "lab_key", tmp_path / "other_key"
    _ok(["keygen", str(lab)])
    _ok(["keygen", str(other)])
    assert stat.S_IMODE(lab.stat().st_mode) == 0o600
    _refused(["keygen", str(lab)], "already exists")  # never overwrites a key
    plan = tmp_path / "plan.json"
    assert "signed" in _ok(["compile", str(TASK), "-o", str(plan), "--sign", str(lab)])
    sig = Path(str(plan) + ".sig")
    assert json.loads(sig.read_text())["algorithm"] == "ed25519"
    assert "signature ok" in _ok(["verify", str(plan), "--require-signature", f"{lab}.pub"])
    # signed by somebody else
    _refused(["verify", str(plan), "--require-signature", f"{other}.pub"], "not valid for the key")
    # a private key where a public one is expected, and garbage
    _refused(["verify", str(plan), "--require-signature", str(TASK)], "not a usable public key")
    # the signature of another plan
    plan2 = tmp_path / "plan2.json"
    _ok(["compile", str(EXAMPLES / "drill_insertion" / "task.yaml"), "-o", str(plan2)])
    Path(str(plan2) + ".sig").write_text(sig.read_text())
    _refused(["verify", str(plan2), "--require-signature", f"{lab}.pub"], "not this plan")
    # a forged signature value for the right hash
    d = json.loads(sig.read_text())
    d["signature"] = d["signature"][:-4] + (
        "AAA=" if not d["signature"].endswith("AAA=") else "BBB="
    )
    sig.write_text(json.dumps(d))
    _refused(["verify", str(plan), "--require-signature", f"{lab}.pub"], "not valid for the key")
    # no signature at all: run refuses before any motion
    sig.unlink()
    out = tmp_path / "run"
    _refused(
        ["run", str(plan), "--sim", "--require-signature", f"{lab}.pub", "--out", str(out)],
        "no signature beside the plan",
    )
    assert not out.exists()
