"""How well a chat model drafts task files with ``costream draft`` (needs a reachable model).

Per instruction: whether the draft converged, in how many rounds, with how many tokens,
and whether one simulated run of the drafted plan succeeds as the world judge sees it
(``costream run --sim``'s exit code: 0 only when the run completed and the world check
passed). The instructions are every example's own (its task file's ``instruction`` with its
scene; an inline scene is written out as ``scene.yaml``), the same instruction and scene
once, plus the few new ones in :data:`NEW_CASES` on the examples' scenes.

Each case runs in a copy of its example folder in a temporary directory (the draft writes
its task beside the scene); the run folders (replies, task files, diagnostics, transcript)
go to ``--out`` (default ``runs/bench_draft/``), with ``results.json`` and a Markdown table.
The key comes from the environment (COSTREAM_LLM_API_KEY or OPENAI_API_KEY), as for
``costream draft``; a local server needs none.

    python benchmarks/bench_draft.py --base-url http://localhost:8000/v1 --model NAME
        [--only drill_insertion,cup_to_plate] [--max-rounds 4] [--no-sim] [--out DIR]

Without a model it refuses (exit 2) after one probe of the endpoint: nothing is drafted.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "examples"

#: (example folder whose scene is used, instruction): instructions no example has
NEW_CASES = [
    ("drill_insertion", "Insert the drill bit 15 mm deep into the bore of the fixture, slowly."),
    ("square_peg_insertion", "Pick up the square peg and push it 10 mm into the square hole."),
    ("cup_to_plate", "Pick up the cup and set it down gently on the plate."),
]


def costream(*args: str) -> list[str]:
    exe = Path(sys.executable).with_name("costream")
    return [str(exe), *args] if exe.exists() else [sys.executable, "-m", "costream_compiler", *args]


def probe(base_url: str, model: str) -> str | None:
    """Why no model can be asked at ``base_url`` (None: it answers)."""
    try:
        import openai
    except ImportError:
        return "the 'openai' client package is not installed: pip install 'costream[llm]'"
    from costream_compiler.draft.client import ModelError, api_key_from_environment

    try:
        key = api_key_from_environment(base_url)
    except ModelError as e:
        return str(e)
    with openai.OpenAI(api_key=key, base_url=base_url, timeout=10.0, max_retries=0) as c:
        try:
            c.models.list()
        except openai.APIConnectionError as e:
            return f"no model server reachable at {base_url}: {e}"
        except openai.APIStatusError as e:
            if e.status_code in (401, 403):
                return f"the server at {base_url} refused the key (HTTP {e.status_code})"
            # 404 and the like: a server without /models still answers chat completions
    return None


def cases(only: set[str] | None) -> list[dict[str, Any]]:
    out, seen = [], set()
    for task in sorted(EXAMPLES.glob("*/task.yaml")):
        doc = yaml.safe_load(task.read_text(encoding="utf-8"))
        scene = doc["scene"]
        scene_text = (
            (task.parent / scene).read_text(encoding="utf-8")
            if isinstance(scene, str)
            else yaml.safe_dump(scene, sort_keys=False)
        )
        key = (scene_text, doc["instruction"])
        if key in seen:
            continue
        seen.add(key)
        out.append(
            {
                "example": task.parent.name,
                "instruction": doc["instruction"],
                "scene_text": scene_text,
                "new": False,
            }
        )
    for example, instruction in NEW_CASES:
        scene_text = (EXAMPLES / example / "scene.yaml").read_text(encoding="utf-8")
        out.append(
            {"example": example, "instruction": instruction, "scene_text": scene_text, "new": True}
        )
    return [c for c in out if only is None or c["example"] in only]


def run_case(case: dict[str, Any], args: argparse.Namespace, out: Path, n: int) -> dict[str, Any]:
    name = f"{n:02d}-{case['example']}"
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / case["example"]
        shutil.copytree(EXAMPLES / case["example"], work)
        for f in work.glob("*.yaml"):
            f.unlink()  # the example's own task is not shown to the model
        (work / "scene.yaml").write_text(case["scene_text"], encoding="utf-8")
        task = work / "task.yaml"
        t0 = time.perf_counter()
        d = subprocess.run(
            costream(
                "draft",
                case["instruction"],
                "--scene",
                str(work / "scene.yaml"),
                "--model",
                args.model,
                "--base-url",
                args.base_url,
                "--max-rounds",
                str(args.max_rounds),
                "-o",
                str(task),
                "--run-dir",
                str(out / name),
            ),
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
        summary_file = out / name / "summary.json"
        summary = json.loads(summary_file.read_text()) if summary_file.exists() else {}
        row = {
            "case": name,
            "example": case["example"],
            "new": case["new"],
            "instruction": case["instruction"],
            "draft_exit": d.returncode,
            "converged": bool(summary.get("converged")),
            "rounds": len(summary.get("rounds", [])),
            "tokens": summary.get("tokens"),
            "draft_s": round(wall, 1),
            "sim_success": None,
        }
        if d.returncode == 2:
            row["error"] = d.stderr.strip().splitlines()[-1] if d.stderr.strip() else ""
        if row["converged"] and not args.no_sim:
            plan = out / name / "drafted.plan.json"
            c = subprocess.run(
                costream("compile", str(task), "-o", str(plan)), capture_output=True, text=True
            )
            if c.returncode == 0:
                r = subprocess.run(
                    costream(
                        "run",
                        str(plan),
                        "--sim",
                        "--quiet",
                        "--seed",
                        "0",
                        "--out",
                        str(out / name / "sim"),
                    ),
                    capture_output=True,
                    text=True,
                    env={**os.environ, "MUJOCO_GL": "egl"},
                )
                row["sim_success"] = r.returncode == 0
                row["sim_summary"] = r.stdout.strip().splitlines()[-1:] if r.stdout else []
            if task.exists():
                shutil.copy(task, out / name / "drafted.task.yaml")
    return row


def table(rows: list[dict[str, Any]], model: str) -> str:
    lines = [
        f"Model: `{model}`",
        "",
        "| case | instruction | converged | rounds | tokens | sim success |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        sim = "—" if r["sim_success"] is None else ("yes" if r["sim_success"] else "no")
        lines.append(
            f"| {r['case']}{' (new)' if r['new'] else ''} | {r['instruction']} | "
            f"{'yes' if r['converged'] else 'no'} | {r['rounds']} | {r['tokens']} | "
            f"{sim} |"
        )
    ok = [r for r in rows if r["converged"]]
    lines += [
        "",
        f"converged {len(ok)}/{len(rows)}; simulated success "
        f"{sum(1 for r in rows if r['sim_success'])}/{len(rows)}",
    ]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base-url", required=True, help="OpenAI-compatible endpoint (…/v1)")
    ap.add_argument("--model", required=True)
    ap.add_argument("--max-rounds", type=int, default=4)
    ap.add_argument("--only", help="comma-separated example folders")
    ap.add_argument("--no-sim", action="store_true", help="skip the simulated runs")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_draft"))
    args = ap.parse_args()
    from costream_compiler.draft.client import public_url

    why = probe(args.base_url, args.model)
    if why is not None:
        print(f"error: {why}; nothing drafted", file=sys.stderr)
        return 2
    if args.out.exists():
        print(f"error: {args.out} exists already; give a new --out", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True)
    only = set(args.only.split(",")) if args.only else None
    rows = []
    for n, case in enumerate(cases(only), 1):
        row = run_case(case, args, args.out, n)
        rows.append(row)
        print(
            f"{row['case']}: converged={row['converged']} rounds={row['rounds']} "
            f"tokens={row['tokens']} sim_success={row['sim_success']}",
            flush=True,
        )
    (args.out / "results.json").write_text(
        json.dumps(
            {"model": args.model, "base_url": public_url(args.base_url), "rows": rows}, indent=2
        )
        + "\n"
    )
    (args.out / "table.md").write_text(table(rows, args.model))
    print(table(rows, args.model))
    return 0


if __name__ == "__main__":
    sys.exit(main())
