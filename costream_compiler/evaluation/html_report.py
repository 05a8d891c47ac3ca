"""``costream eval --html``: the sweep's table as one self-contained page, ``OUT/report.html``.

Successes/trials per task x condition with the 95 % Wilson interval (a table and an inline
SVG chart), and every trial of ``OUT/trials.jsonl`` with what it drew and how it ended,
linked to its run folder's own ``report.html`` (``OUT/runs/<task>/<condition>/seed<N>``,
written by the trials of an ``--html`` sweep). Nothing is fetched from anywhere.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from costream_runtime.report_html import CHECK_JS, CSS

W, BAR_H, GAP, LEFT = 1000, 18, 6, 230
COND_COLOURS = {"full": "#2e7d32", "ablate-reactive": "#ef6c00", "open-loop": "#6a1b9a"}


def success_chart(table: dict[str, Any]) -> str:
    """Horizontal bars: success rate per task x condition, whiskers for the Wilson interval."""
    e = html.escape
    conds = table["conditions"]
    rows = [(r["task"], c, r[c]) for r in table["rows"] for c in conds]
    h = 40 + len(rows) * (BAR_H + GAP) + 24
    pw = W - LEFT - 20

    def X(v: float) -> float:
        return LEFT + v * pw

    out = [
        f'<svg class="plot" id="plot-success" data-plot="success" viewBox="0 0 {W} {h}" '
        'role="img" aria-label="success rate per task and condition">',
        f'<text class="title" x="{LEFT}" y="16">Success rate with 95 % Wilson interval</text>',
    ]
    for v in (0.0, 0.25, 0.5, 0.75, 1.0):
        x = X(v)
        out.append(f'<line class="grid" x1="{x:.1f}" x2="{x:.1f}" y1="28" y2="{h - 22}"/>')
        out.append(
            f'<text class="tick" x="{x:.1f}" y="{h - 8}" text-anchor="middle">{v:.0%}</text>'
        )
    y = 32
    for task, c, cell in rows:
        n, k = cell["trials"], cell["successes"]
        lo, hi = cell["wilson95"]
        rate = k / n if n else 0.0
        colour = COND_COLOURS.get(c, "#1f77b4")
        tip = f"{task} {c}: {k}/{n} [{lo:.2f}, {hi:.2f}]"
        out.append(
            f'<text class="tick" x="{LEFT - 8}" y="{y + 13}" text-anchor="end">'
            f"{e(task)} · {e(c)}</text>"
        )
        out.append(
            f'<rect class="series bar" data-points="1" x="{LEFT}" y="{y}" '
            f'width="{max(rate * pw, 1):.1f}" height="{BAR_H}" fill="{colour}" opacity="0.8">'
            f"<title>{e(tip)}</title></rect>"
        )
        ym = y + BAR_H / 2
        out.append(
            f'<line class="whisker" x1="{X(lo):.1f}" x2="{X(hi):.1f}" y1="{ym}" y2="{ym}" '
            f'stroke="#111" stroke-width="1.5"/>'
        )
        out.append(
            f'<text class="legend" x="{X(max(rate, hi)) + 6:.1f}" y="{y + 13}">{k}/{n}</text>'
        )
        y += BAR_H + GAP
    out.append("</svg>")
    return "\n".join(out)


def read_records(out: Path) -> list[dict[str, Any]]:
    from costream_compiler.evaluation.runner import read_done

    return [r for _, r in sorted(read_done(out / "trials.jsonl").items())]


def build_eval_html(
    out: Path, table: dict[str, Any], records: list[dict[str, Any]], extra: str = ""
) -> str:
    """The page; ``extra``: HTML put before the per-task table (``eval --family``'s table
    by class, :func:`costream_compiler.families.evaluate.class_table_html`)."""
    e = html.escape
    conds = table["conditions"]
    body = [f"<h1>costream eval {e(out.name)}</h1>"]
    profiles = table.get("profiles") or []
    body.append(
        "<p class='muted'>"
        + e(
            f"{table.get('trials_per_cell', '?')} trials per task and condition; randomised "
            f"worlds from {', '.join(profiles) or 'the evaluation profile'}"
        )
        + "</p>"
    )
    body.append(extra)
    head = "<tr><th>task</th>" + "".join(f"<th>{e(c)}</th>" for c in conds) + "</tr>"
    rows = []
    for r in table["rows"]:
        cells = []
        for c in conds:
            x = r[c]
            lo, hi = x["wilson95"]
            extra = f" ({x['sim_unstable']} unstable, not counted)" if x["sim_unstable"] else ""
            fails = ", ".join(f"{k}: {v}" for k, v in x["failures_by_stage"].items())
            cells.append(
                f"<td><b>{x['successes']}/{x['trials']}</b> [{lo:.2f}, {hi:.2f}]{e(extra)}"
                + (f"<br><span class='muted'>failed at {e(fails)}</span>" if fails else "")
                + "</td>"
            )
        rows.append(f"<tr><td>{e(r['task'])}</td>{''.join(cells)}</tr>")
    body += ["<h2>Table</h2>", f"<table><thead>{head}</thead><tbody>", *rows, "</tbody></table>"]
    body.append(success_chart(table))
    body.append("<h2>Trials</h2>")
    th = [
        "task", "condition", "seed", "outcome", "failed at", "reason", "true peak |F| (N)",
        "sim (s)", "wall (s)", "run",
    ]  # fmt: skip
    trows = []
    for rec in records:
        ok = bool(rec.get("success"))
        link = ""
        rd = rec.get("run_dir")
        if rd:
            page = out / rd / "report.html"
            href = f"{rd}/report.html" if page.is_file() else f"{rd}/"
            link = f'<a class="run-link" href="{e(href)}">{e(rd)}</a>'
        cls = "success" if ok else "failure"
        vals = [
            rec.get("task"), rec.get("condition"), rec.get("seed"),
            "success" if ok else "failed", rec.get("failed_stage") or "",
            rec.get("failure_reason") or "", rec.get("true_peak_force_n", ""),
            rec.get("duration_s", ""), rec.get("wall_s", ""),
        ]  # fmt: skip
        trows.append(
            f'<tr class="{cls}">' + "".join(f"<td>{e(str(v))}</td>" for v in vals)
            + f"<td>{link}</td></tr>"
        )  # fmt: skip
    body.append(
        "<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in th) + "</tr></thead><tbody>"
    )
    body += trows
    body.append("</tbody></table>")
    body.append('<pre id="render-check" hidden></pre>')
    title = f"costream eval {out.name}"
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{e(title)}</title><style>{CSS}</style></head><body>\n"
        + "\n".join(body)
        + f"\n<script>{CHECK_JS}</script>\n</body></html>\n"
    )


def write_eval_html(out: Path, table: dict[str, Any] | None = None, extra: str = "") -> Path:
    """Write ``OUT/report.html`` from the table (default: ``OUT/table.json``) and the
    trials in ``OUT/trials.jsonl`` (``extra``: as for :func:`build_eval_html`)."""
    from costream_plan.safe_io import write_text_atomic

    out = Path(out)
    if table is None:
        table = json.loads((out / "table.json").read_text())
    path = out / "report.html"
    write_text_atomic(path, build_eval_html(out, table, read_records(out), extra))
    return path
