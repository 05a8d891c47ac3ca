"""``costream eval --family``: draw a set of a family into ``OUT/tasks``, compile each
variant, run the ones that compile with the ordinary eval machinery (every condition,
``--perturb``, ``--jobs``, ``--resume``), and tabulate the trials broken down by class
(``OUT/family_table.md`` / ``.json``).

In the class table a variant the compiler refuses is *refused*: shown in its own column and
counted, with its trials, as failures (never dropped), and a trial whose simulation diverged
counts as a failure too (the per-task ``table.md`` reports those beside its cells instead).
"""

from __future__ import annotations

import html
import json
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from costream_compiler.evaluation.trial import wilson_interval
from costream_compiler.families.generate import MANIFEST, draw_variants, write_set

#: where ``OUT`` holds the drawn set
TASKS_DIR = "tasks"


@dataclass
class FamilySet:
    """A drawn set on disk: its manifest, the tasks that compiled, the refused ones."""

    manifest: dict[str, Any]
    compiled: list[Path] = field(default_factory=list)
    refused: dict[str, str] = field(default_factory=dict)  # task -> the compiler's reason


def _first_lines(text: str, n: int = 3) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return " | ".join(lines[:n])


def compile_variants(root: Path, manifest: dict[str, Any]) -> FamilySet:
    """Compile every variant's nominal plan; a refusal is recorded with its reason."""
    from costream_compiler.errors import CostreamError
    from costream_compiler.evaluation.trial import _nominal

    fs = FamilySet(manifest)
    for v in manifest["variants"]:
        task = root / v["path"]
        try:
            _nominal(str(task))
        except CostreamError as e:
            fs.refused[v["task"]] = _first_lines(str(e))
            continue
        fs.compiled.append(task)
    return fs


def generate_into(family: Path, seed: int, tasks: int, out: Path, resume: bool) -> FamilySet:
    """Draw the set into ``out/tasks`` and compile it. With ``resume`` the set there must be
    one this family and seed drew (each variant folder in it the same files; a larger or
    smaller ``tasks`` keeps the variants both have, as their trials in ``trials.jsonl``);
    without, a drawn set there is replaced."""
    spec, variants = draw_variants(family, seed, tasks)
    root = out / TASKS_DIR
    if root.exists():
        if not (root / MANIFEST).is_file():
            raise ValueError(f"{root}: exists and is not a drawn set; choose a new --out")
        if resume and not _same_draw(root, spec.family, seed, variants):
            raise ValueError(
                f"--resume: {root} holds a set drawn otherwise than from {family} with seed "
                f"{seed}; pass the same --family and --seed, or a new --out"
            )
        shutil.rmtree(root)
    out.mkdir(parents=True, exist_ok=True)
    write_set(family, spec, seed, variants, root)
    manifest = json.loads((root / MANIFEST).read_text())
    return compile_variants(root, manifest)


def _same_draw(root: Path, family: str, seed: int, variants: list[Any]) -> bool:
    """Does the set in ``root`` hold what ``family`` with ``seed`` draws, variant by variant?"""
    old = json.loads((root / MANIFEST).read_text())
    if old.get("family") != family or old.get("seed") != seed:
        return False
    for entry in old.get("variants", []):
        i = int(entry["index"])
        if i >= len(variants):
            continue
        folder = root / entry["task"]
        for name, text in variants[i].files.items():
            if not (folder / name).is_file() or (folder / name).read_text() != text:
                return False
    return True


def failure_key(rec: dict[str, Any]) -> str:
    """``stage (why)``: the failed stage and the guard that stopped it (``no_progress``,
    ``timeout``, ...) or ``judge`` when the run ended but the true world was not right."""
    stage = str(rec.get("failed_stage"))
    reason = str(rec.get("failure_reason") or "")
    m = re.match(r"safe_stop: (\w+)", reason)
    if m:
        return f"{stage} ({m.group(1)})"
    if "true contact force" in reason:
        return f"{stage} (true force over the guard limit)"
    return f"{stage} (judge)" if rec.get("stages_done") == rec.get("stages_total") else stage


def _cell(recs: list[dict[str, Any]], refused_trials: int) -> dict[str, Any]:
    n = len(recs) + refused_trials
    k = sum(1 for r in recs if r.get("success") and not r.get("sim_unstable"))
    lo, hi = wilson_interval(k, n)
    failures: dict[str, int] = {}
    for r in recs:
        if not r.get("success") or r.get("sim_unstable"):
            key = "diverged" if r.get("sim_unstable") else failure_key(r)
            failures[key] = failures.get(key, 0) + 1
    if refused_trials:
        failures["refused"] = refused_trials
    return {
        "successes": k,
        "trials": n,
        "wilson95": [round(lo, 3), round(hi, 3)],
        "diverged": sum(1 for r in recs if r.get("sim_unstable")),
        "refused_trials": refused_trials,
        "failures": dict(sorted(failures.items())),
    }


def class_table(
    fs: FamilySet, records: list[dict[str, Any]], conditions: list[str], trials: int
) -> dict[str, Any]:
    """Per class (each label and value, and ``all``) x condition: successes / trials, a
    refused variant's ``trials`` counted as failed trials, a diverged trial as a failure."""
    labels = {v["task"]: v["labels"] for v in fs.manifest["variants"]}
    by_task: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        by_task.setdefault((r["task"], r["condition"]), []).append(r)
    groups: list[tuple[str, str, list[str]]] = [("all", "all", sorted(labels))]
    for cls in fs.manifest["classes"]:
        for value in sorted({lab[cls] for lab in labels.values()}):
            groups.append((cls, value, sorted(t for t, lab in labels.items() if lab[cls] == value)))
    rows = []
    for cls, value, tasks in groups:
        row: dict[str, Any] = {
            "class": cls,
            "value": value,
            "variants": len(tasks),
            "refused": sum(1 for t in tasks if t in fs.refused),
        }
        for c in conditions:
            recs = [r for t in tasks for r in by_task.get((t, c), [])]
            row[c] = _cell(recs, trials * row["refused"])
        rows.append(row)
    return {
        "family": fs.manifest["family"],
        "seed": fs.manifest["seed"],
        "seed_use": fs.manifest["seed_use"],
        "tasks": fs.manifest["tasks"],
        "trials_per_variant": trials,
        "conditions": conditions,
        "rows": rows,
        "refused": dict(sorted(fs.refused.items())),
    }


def class_table_markdown(table: dict[str, Any]) -> str:
    conds = table["conditions"]
    lines = [
        f"Family '{table['family']}', seed {table['seed']} ({table['seed_use']}), "
        f"{table['tasks']} variants x {table['trials_per_variant']} trials",
        "",
        "| class | value | variants | refused | " + " | ".join(conds) + " |",
        "|---|---|---|---|" + "---|" * len(conds),
    ]
    for row in table["rows"]:
        cells = []
        for c in conds:
            x = row[c]
            lo, hi = x["wilson95"]
            cell = f"{x['successes']}/{x['trials']} [{lo:.2f}, {hi:.2f}]"
            if x["diverged"]:
                cell += f" ({x['diverged']} diverged)"
            cells.append(cell)
        lines.append(
            f"| {row['class']} | {row['value']} | {row['variants']} | {row['refused']} | "
            + " | ".join(cells)
            + " |"
        )
    lines += [
        "",
        "successes/trials [95 % Wilson interval]; a refused variant's trials count as "
        "failures, and so does a trial whose simulation diverged.",
    ]
    fails = [(row, c) for row in table["rows"][:1] for c in conds]
    for row, c in fails:
        if row[c]["failures"]:
            parts = ", ".join(f"{k} {v}" for k, v in row[c]["failures"].items())
            lines.append(f"Failures ({c}, all variants), by stage (guard): {parts}.")
    if table["refused"]:
        lines += ["", "Refused by the compiler:", ""]
        lines += [f"- {t}: {why}" for t, why in table["refused"].items()]
    return "\n".join(lines) + "\n"


def class_table_html(table: dict[str, Any]) -> str:
    """The table by class as an HTML section (for ``OUT/report.html``)."""
    e = html.escape
    conds = table["conditions"]
    head = "".join(f"<th>{e(h)}</th>" for h in ["class", "value", "variants", "refused", *conds])
    rows = []
    for row in table["rows"]:
        cells = [row["class"], row["value"], row["variants"], row["refused"]]
        tds = "".join(f"<td>{e(str(v))}</td>" for v in cells)
        for c in conds:
            x = row[c]
            lo, hi = x["wilson95"]
            fails = ", ".join(f"{k}: {v}" for k, v in x["failures"].items())
            tds += (
                f"<td><b>{x['successes']}/{x['trials']}</b> [{lo:.2f}, {hi:.2f}]"
                + (f"<br><span class='muted'>{e(fails)}</span>" if fails else "")
                + "</td>"
            )
        rows.append(f"<tr>{tds}</tr>")
    refused = "".join(f"<li>{e(t)}: {e(why)}</li>" for t, why in table["refused"].items())
    return (
        f"<h2>By class: family {e(table['family'])}, seed {table['seed']} "
        f"({e(table['seed_use'])})</h2>"
        "<p class='muted'>a refused variant's trials count as failures, and so does a trial "
        "whose simulation diverged</p>"
        f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        + (f"<h3>Refused by the compiler</h3><ul>{refused}</ul>" if refused else "")
    )


def write_class_table(out: Path, table: dict[str, Any]) -> str:
    (out / "family_table.json").write_text(json.dumps(table, indent=2, sort_keys=True) + "\n")
    md = class_table_markdown(table)
    (out / "family_table.md").write_text(md)
    return md
