"""``costream report RUN_DIR --html``: one self-contained page about a run.

``RUN_DIR/report.html`` holds, with nothing fetched from anywhere (inline SVG plots, key
frames and the video as ``data:`` URIs): the verdict and the world judge's checks, the stage
timeline with guard events, the force against each stage's guard limit and force target,
the pose error, the tactile residual and the in-hand estimate, the gripper width, the
stage and event tables, and the key frames and video of a run recorded with ``--video``.
A run folder written before a quantity was logged gets the page without that plot.

A short script at the end of the page writes what the browser laid out (each plot's size
and drawn points) into ``<pre id="render-check">``, which the tests read back from headless
Chromium.
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from costream_runtime import svg_plot as sp
from costream_runtime.report import RunFolderError, load_run

#: the video is embedded up to this size, linked beside the page above it
MAX_EMBED_VIDEO_BYTES = 40_000_000
#: optional log columns (older run folders lack some) and their widths (0: any rows)
_OPTIONAL = {"stage": 1, "gripper_width": 1, "residual": 6, "wrench_F": 6, "tactile": 12}

CSS = """
body{font:14px/1.45 system-ui,-apple-system,Segoe UI,sans-serif;margin:0 auto;max-width:1100px;
padding:12px 20px;color:#222}
h1{font-size:22px;margin:8px 0} h2{font-size:17px;margin:22px 0 6px;border-bottom:1px solid #ddd}
.verdict{display:inline-block;padding:2px 10px;border-radius:4px;color:#fff;font-weight:600}
.ok{background:#2e7d32}.bad{background:#c62828} .muted{color:#666}
svg.plot{width:100%;height:auto;display:block;margin:4px 0 10px;background:#fff}
svg .frame{fill:none;stroke:#999} svg .grid{stroke:#eee} svg .tick{font-size:11px;fill:#555}
svg .title{font-size:13px;font-weight:600;fill:#222} svg .ylabel{font-size:11px;fill:#444}
svg .legend{font-size:11px;fill:#333} svg .series{stroke-width:1.2}
svg .limit{stroke-width:1.6;stroke-dasharray:6 4} svg .event{stroke-width:1;opacity:.6}
svg .span-a{fill:#f6f8fb} svg .span-b{fill:#eef2f7}
svg .stage-done{fill:#a5d6a7;stroke:#2e7d32} svg .stage-stopped{fill:#ef9a9a;stroke:#c62828}
svg .stage-label{font-size:11px;fill:#1b3d1d}
table{border-collapse:collapse;width:100%;font-size:13px;margin:4px 0 10px}
th,td{border:1px solid #ddd;padding:3px 6px;text-align:left;vertical-align:top}
th{background:#f4f4f4} tr.failure td,tr.safe_stop td{background:#fdecea}
tr.recovery td,tr.reground td{background:#fff4e0} tr.success td{background:#edf7ed}
.frames{display:grid;grid-template-columns:repeat(auto-fill,minmax(320px,1fr));gap:8px}
.frames figure{margin:0} .frames img{width:100%;display:block;border:1px solid #ccc}
.frames figcaption{font-size:12px;color:#444} video{width:100%;background:#000}
code{background:#f4f4f4;padding:0 3px}
pre.judge{font-size:13px;line-height:1.45;background:#fafafa;border:1px solid #eee;padding:6px}
pre.judge .pass{color:#2e7d32} pre.judge .fail{color:#c62828;font-weight:600}
p.failure{font-size:15px;background:#fdecea;padding:6px 8px;border-left:4px solid #c62828}
"""

#: writes the laid-out plots into #render-check (read by the Chromium test)
CHECK_JS = """
(function(){
  var out = {plots: {}, frames: 0, video: !!document.querySelector('video')};
  document.querySelectorAll('svg.plot').forEach(function(s){
    var r = s.getBoundingClientRect(), n = 0;
    s.querySelectorAll('.series').forEach(function(el){
      n += parseInt(el.getAttribute('data-points') || '0', 10); });
    out.plots[s.getAttribute('data-plot')] = {width: r.width, height: r.height, points: n,
      limits: s.querySelectorAll('.limit').length, stages: s.querySelectorAll('.stage').length};
  });
  document.querySelectorAll('.frames img').forEach(function(im){
    if (im.complete && im.naturalWidth > 0) out.frames += 1; });
  document.getElementById('render-check').textContent = JSON.stringify(out);
})();
"""


def load_run_folder(run_dir: Path) -> dict[str, Any]:
    """Log (checked and optional columns), events, summary and video info of a run folder."""
    from costream_plan.safe_io import SafeIOError, read_bytes_file, read_text_file
    from costream_runtime.report import MAX_LOG_BYTES

    run_dir = Path(run_dir)
    log, events = load_run(run_dir)
    raw = read_bytes_file(run_dir / "log.npz", what="run log", max_bytes=MAX_LOG_BYTES)
    with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
        n = len(log["t_s"])
        for k, width in _OPTIONAL.items():
            if k not in npz.files:
                continue
            a = np.asarray(npz[k], dtype=float)
            rows_ok = k == "tactile" or a.shape[0] == n
            if (
                rows_ok
                and a.ndim == (1 if width == 1 else 2)
                and (width == 1 or a.shape[1] == width)
            ):
                log[k] = a

    def read_json(name: str) -> Any:
        p = run_dir / name
        if not p.is_file():
            return None
        try:
            return json.loads(read_text_file(p, what=name, max_bytes=10_000_000))
        except (SafeIOError, json.JSONDecodeError) as e:
            raise RunFolderError(f"{p}: not readable JSON ({e})") from None

    return {
        "dir": run_dir,
        "log": log,
        "events": events,
        "summary": read_json("summary.json") or {},
        "video": read_json("video.json"),
    }


def _spans(stages: list[dict[str, Any]]) -> list[tuple[float, float, str]]:
    return [(float(s["t_start_s"]), float(s["t_end_s"]), s["name"]) for s in stages]


def _events(events: list[dict[str, Any]]) -> list[tuple[float, str, str]]:
    out = []
    for ev in events:
        if ev["kind"] == "stage_start":
            continue
        g = f" {ev.get('guard')} = {ev.get('value', 0):.4g}" if ev.get("guard") else ""
        out.append(
            (
                float(ev["t_s"]),
                ev["kind"],
                f"{ev['t_s']:.3f} s {ev['stage']}: {ev['kind']}{g} {ev.get('detail', '')}".strip(),
            )
        )
    return out


def _stages_from_log(log: dict[str, np.ndarray], events: list[dict[str, Any]]) -> list[dict]:
    """Stage spans from the events when summary.json has none (an old or partial folder)."""
    starts = [e for e in events if e["kind"] == "stage_start"]
    t_end = float(log["t_s"][-1]) if len(log["t_s"]) else 0.0
    out = []
    for i, e in enumerate(starts):
        end = float(starts[i + 1]["t_s"]) if i + 1 < len(starts) else t_end
        out.append({"name": e["stage"], "t_start_s": e["t_s"], "t_end_s": end, "outcome": "?"})
    return out


def force_plots(run: dict[str, Any], stages: list[dict], spans: list, evs: list) -> list[str]:
    """|F| against each stage's excess-force limit; the force-loop axes against targets."""
    log = run["log"]
    t = log["t_s"]
    F = log["wrench"]
    p = sp.Plot(
        "force",
        "Contact force |F| (estimated from joint torques, tared per stage) "
        "and each stage's excess_force limit",
        "N",
        spans=spans,
        events=evs,
        y_min=0.0,
    )
    p.series.append(sp.Series("|F|", t, np.linalg.norm(F[:, :3], axis=1)))
    for st in stages:
        lim = st.get("excess_force_n")
        if lim is not None:
            p.segments.append(
                sp.Segment(
                    st["t_start_s"],
                    st["t_end_s"],
                    float(lim),
                    f"excess_force limit: {st['name']} {lim:g} N",
                )
            )
    out = [sp.render(p)]
    if "wrench_F" in log:
        q = sp.Plot(
            "force-axes",
            "Force in the composition frame (x, y, z) and each stage's force-loop target",
            "N",
            spans=spans,
            events=evs,
        )
        Ff = log["wrench_F"]
        for i, ax in enumerate("xyz"):
            q.series.append(sp.Series(f"F{ax}", t, Ff[:, i], sp.PALETTE[i]))
        for st in stages:
            for i, ax in enumerate("xyz"):
                if ax in st.get("force_axes", []):
                    f = float(st["force_target"][i])
                    q.segments.append(
                        sp.Segment(
                            st["t_start_s"],
                            st["t_end_s"],
                            f,
                            f"target F{ax}: {st['name']} F{ax} = {f:g} N",
                            sp.PALETTE[i],
                        )
                    )
        out.append(sp.render(q))
    return out


def pose_plots(run: dict[str, Any], spans: list, evs: list) -> list[str]:
    log = run["log"]
    t = log["t_s"]
    err_mm = 1000.0 * np.linalg.norm(log["p_cmd"] - log["p_meas"], axis=1)
    err_deg = np.degrees(np.linalg.norm(log["rot_err"], axis=1))
    a = sp.Plot(
        "pose-error",
        "Pose error: commanded vs measured TCP",
        "mm / deg",
        spans=spans,
        events=evs,
        y_min=0.0,
    )
    a.series += [sp.Series("translation (mm)", t, err_mm), sp.Series("rotation (deg)", t, err_deg)]
    return [sp.render(a)]


def tactile_plots(run: dict[str, Any], spans: list, evs: list) -> tuple[list[str], bool]:
    """The residual applied (per tick) and the tactile in-hand estimate (per frame)."""
    log = run["log"]
    t = log["t_s"]
    out = []
    has = False
    if "residual" in log:
        r = log["residual"]
        p = sp.Plot(
            "tactile-residual",
            "Tactile residual applied (ΔT_tac, composition frame)",
            "mm / deg",
            spans=spans,
            events=evs,
            y_min=0.0,
        )
        p.series += [
            sp.Series("translation (mm)", t, 1000.0 * np.linalg.norm(r[:, :3], axis=1)),
            sp.Series("rotation (deg)", t, np.degrees(np.linalg.norm(r[:, 3:], axis=1))),
        ]
        out.append(sp.render(p))
        has = bool(np.any(r))
    tac = log.get("tactile")
    if tac is not None and len(tac):
        q = sp.Plot(
            "in-hand",
            "In-hand estimate (tactile): the part's offset from its nominal pose, slip since "
            "the grasp",
            "mm / deg",
            spans=spans,
            events=evs,
            t_range=(float(t[0]), float(t[-1])),
            y_min=0.0,
        )
        tt = tac[:, 0]
        q.series += [
            sp.Series(
                "offset (mm)", tt, 1000.0 * np.linalg.norm(tac[:, 4:7], axis=1), markers=True
            ),
            sp.Series(
                "offset (deg)", tt, np.degrees(np.linalg.norm(tac[:, 7:10], axis=1)), markers=True
            ),
            sp.Series("slip (mm)", tt, 1000.0 * tac[:, 10]),
        ]
        out.append(sp.render(q))
        has = True
    return out, has


def gripper_plot(run: dict[str, Any], spans: list, evs: list) -> list[str]:
    log = run["log"]
    if "gripper_width" not in log:
        return []
    p = sp.Plot("gripper", "Gripper width", "mm", spans=spans, events=evs, y_min=0.0)
    p.series.append(sp.Series("width (mm)", log["t_s"], 1000.0 * log["gripper_width"]))
    return [sp.render(p)]


def _table(rows: list[list[Any]], head: list[str], classes: list[str] | None = None) -> str:
    e = html.escape
    out = ["<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr></thead>"]
    out.append("<tbody>")
    for i, r in enumerate(rows):
        cls = f' class="{e(classes[i])}"' if classes else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{e(str(c))}</td>" for c in r) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def _num(v: Any, fmt: str = ".4g") -> str:
    return "" if v is None else format(v, fmt)


def media_section(run: dict[str, Any]) -> str:
    """Key frames (and the video, embedded when small) of a run recorded with --video."""
    video = run["video"]
    if not video:
        return (
            '<p class="muted">No video or key frames: record the run with '
            "<code>costream run ... --sim --out DIR --video</code>.</p>"
        )
    e = html.escape
    out = []
    vpath = Path(video.get("path", ""))
    if not vpath.is_absolute() and not vpath.exists():
        vpath = run["dir"] / vpath.name
    if vpath.is_file():
        size = vpath.stat().st_size
        if size <= MAX_EMBED_VIDEO_BYTES:
            b64 = base64.b64encode(vpath.read_bytes()).decode()
            out.append(
                f'<video controls preload="metadata" src="data:video/mp4;base64,{b64}"></video>'
            )
        else:
            out.append(
                f'<p><a href="{e(vpath.name)}">{e(vpath.name)}</a> '
                f"({size / 1e6:.0f} MB, not embedded)</p>"
            )
        out.append(
            f'<p class="muted">{e(str(video.get("frames")))} frames at '
            f"{video.get('fps')} fps from {e(', '.join(video.get('cameras', [])))}; "
            "stages are the file's chapters.</p>"
        )
    frames = []
    for kf in video.get("keyframes", []):
        p = run["dir"] / str(kf.get("file", ""))
        if p.is_file() and p.parent.name == "frames":
            b64 = base64.b64encode(p.read_bytes()).decode()
            frames.append(
                f'<figure><img alt="{e(kf.get("why", ""))}" '
                f'src="data:image/jpeg;base64,{b64}"><figcaption>{kf["t_s"]:.2f} s: '
                f"{e(kf.get('why', ''))}</figcaption></figure>"
            )
    if frames:
        out.append('<div class="frames">' + "\n".join(frames) + "</div>")
    return "\n".join(out)


def _judge_block(lines: list[str]) -> str:
    """The world judge's lines (runtime/outcome_text.py), a passed item green, a failed
    one red."""
    out = []
    for ln in lines:
        cls = "fail" if ln.endswith("✗") else "pass" if ln.endswith("✓") else ""
        text = html.escape(ln)
        out.append(f"<span class='{cls}'>{text}</span>" if cls else text)
    return "<pre class='judge'>" + "\n".join(out) + "</pre>"


def build_html(run: dict[str, Any]) -> str:
    """The report page of a loaded run folder (:func:`load_run_folder`)."""
    e = html.escape
    log, events, summary = run["log"], run["events"], run["summary"]
    stages = summary.get("stages") or _stages_from_log(log, events)
    spans, evs = _spans(stages), _events(events)
    t_end = float(log["t_s"][-1]) if len(log["t_s"]) else 0.0
    ok = summary.get("task_success")
    verdict = ("SUCCESS", "ok") if ok else ("FAILED", "bad") if ok is False else ("?", "muted")
    from costream_runtime.outcome_text import failure_line, forces_text, world_lines

    # the task's instruction is the title (a run folder written before it was recorded:
    # the folder's name)
    title = summary.get("instruction") or f"costream run {run['dir'].name}"
    head = [
        f"<h1>{e(title)} <span class='verdict {verdict[1]}'>{verdict[0]}</span></h1>",
        "<p class='muted'>"
        + e(
            f"run {run['dir'].name}, plan {str(summary.get('plan_sha256', '?'))[:12]}, "
            f"seed {summary.get('seed')}, "
            f"{summary.get('stages_done', '?')}/{summary.get('stages_total', '?')} stages, "
            f"{summary.get('duration_s', t_end):.2f} s simulated, {forces_text(summary)}"
            + (f", ablate {summary['ablate']}" if summary.get("ablate") else "")
            + (f", perturb {summary['perturb']}" if summary.get("perturb") else "")
        )
        + "</p>",
    ]
    world = summary.get("world") or {}
    fail = failure_line(summary) if ok is False else None
    if fail:  # the failing stage and value first
        head.append(f"<p class='failure'>{e(fail[0].upper() + fail[1:])}</p>")
    if world:
        head.append(_judge_block(world_lines(world)))
    body = [*head, "<h2>Timeline</h2>", sp.timeline(stages, events, t_end)]
    body += ["<h2>Force</h2>", *force_plots(run, stages, spans, evs)]
    body += ["<h2>Pose error</h2>", *pose_plots(run, spans, evs)]
    tplots, _ = tactile_plots(run, spans, evs)
    body += ["<h2>Tactile residual and in-hand estimate</h2>", *tplots]
    for oid, ih in (summary.get("in_hand") or {}).items():
        body.append(
            f"<p>In-hand estimate of <b>{e(oid)}</b> when the grasp closed: "
            f"{ih['offset_mm']:.3f} mm, {ih['offset_deg']:.3f}° from the planned grasp."
            "</p>"
        )
    if not tplots:
        body.append("<p class='muted'>No tactile data in this run folder.</p>")
    body += ["<h2>Gripper</h2>", *gripper_plot(run, spans, evs)]
    body.append("<h2>Stages</h2>")
    body.append(
        _table(
            [
                [
                    s["name"],
                    s.get("kind", ""),
                    s.get("outcome", ""),
                    _num(s["t_start_s"], ".3f"),
                    _num(s["t_end_s"], ".3f"),
                    s.get("retries", ""),
                    _num(s.get("peak_force_n")),
                    _num(s.get("excess_force_n")),
                    ", ".join(
                        f"F{a}={s['force_target'][i]:g}"
                        for i, a in enumerate("xyz")
                        if a in s.get("force_axes", [])
                    ),
                ]
                for s in stages
            ],
            [
                "stage",
                "kind",
                "outcome",
                "start (s)",
                "end (s)",
                "retries",
                "peak |F| (N)",
                "excess_force limit (N)",
                "force target (N)",
            ],
        )
    )
    body.append("<h2>Events</h2>")
    body.append(
        _table(
            [
                [
                    f"{ev['t_s']:.3f}",
                    ev["stage"],
                    ev["kind"],
                    ev.get("guard", ""),
                    _num(ev.get("value")) if ev.get("guard") else "",
                    ev.get("detail", ""),
                ]
                for ev in events
            ],
            ["t (s)", "stage", "event", "guard", "value", "detail"],
            [ev["kind"] for ev in events],
        )
    )
    checks = world.get("checks") or []
    if checks:
        body.append("<h2>World judge</h2>")
        body.append(
            "<details><summary>the checks as recorded (summary.json)</summary><pre>"
            + e(json.dumps(checks, indent=1))
            + "</pre></details>"
        )
    body += ["<h2>Key frames and video</h2>", media_section(run)]
    body.append('<pre id="render-check" hidden></pre>')
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<meta name='viewport' content='width=device-width'><title>{e(title)}</title>"
        f"<style>{CSS}</style></head><body>\n"
        + "\n".join(body)
        + f"\n<script>{CHECK_JS}</script>\n</body></html>\n"
    )


def make_html_report(run_dir: Path, out: Path | None = None) -> Path:
    """Write ``RUN_DIR/report.html`` (or ``out``); RunFolderError if the folder is unreadable."""
    from costream_plan.safe_io import SafeIOError, check_output_path, write_text_atomic

    run_dir = Path(run_dir)
    path = Path(out) if out is not None else run_dir / "report.html"
    run = load_run_folder(run_dir)
    try:
        check_output_path(path, what="HTML report")
    except SafeIOError as e:
        raise RunFolderError(str(e)) from None
    page = build_html(run)
    write_text_atomic(path, page)
    return path
