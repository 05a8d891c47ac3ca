"""Small inline-SVG time-series plots for the HTML reports (no plotting library, no network).

A plot is an ``<svg class="plot">`` with a fixed ``viewBox`` that scales to the page width:
axes with ticks, one ``<polyline class="series">`` per series (min/max-decimated to at most
:data:`MAX_POINTS` points, so a peak of one tick survives), horizontal ``<line
class="limit">`` segments over a time span (a stage's guard limit, a force target), shaded
stage spans and event marks with ``<title>`` tooltips.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

MAX_POINTS = 1600
W, H = 1000, 230
LEFT, RIGHT, TOP, BOTTOM = 64, 12, 26, 30
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf")
EVENT_COLOURS = {
    "success": "#2ca02c",
    "failure": "#d62728",
    "safe_stop": "#d62728",
    "recovery": "#ff7f0e",
    "reground": "#ff7f0e",
    "search": "#ff7f0e",
}


@dataclass
class Series:
    label: str
    t: np.ndarray
    y: np.ndarray
    colour: str | None = None
    markers: bool = False  # dots, for sparse samples (25 Hz tactile estimates)


@dataclass
class Segment:
    """A horizontal line from ``t0`` to ``t1`` at ``y`` (a limit or a target)."""

    t0: float
    t1: float
    y: float
    label: str
    colour: str = "#d62728"


@dataclass
class Plot:
    id: str
    title: str
    ylabel: str
    series: list[Series] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)
    spans: list[tuple[float, float, str]] = field(default_factory=list)  # stage spans
    events: list[tuple[float, str, str]] = field(default_factory=list)  # t, kind, text
    t_range: tuple[float, float] | None = None
    y_min: float | None = None


def decimate(t: np.ndarray, y: np.ndarray, n: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ``n`` points: per bucket its minimum and maximum, in time order."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if len(t) <= n:
        return t, y
    k = math.ceil(len(t) / (n // 2))
    m = len(t) // k * k
    tb, yb = t[:m].reshape(-1, k), y[:m].reshape(-1, k)
    i_lo, i_hi = np.argmin(yb, axis=1), np.argmax(yb, axis=1)
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    rows = np.arange(len(tb))
    tt = np.stack([tb[rows, first], tb[rows, second]], axis=1).ravel()
    yy = np.stack([yb[rows, first], yb[rows, second]], axis=1).ravel()
    return np.concatenate([tt, t[m:]]), np.concatenate([yy, y[m:]])


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About ``n`` round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    start = math.ceil(lo / step) * step
    return [round(start + i * step, 10) for i in range(int((hi - start) / step) + 1)]


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def render(p: Plot) -> str:
    """The plot as an ``<svg>`` element (a string)."""
    ts = [s.t for s in p.series if len(s.t)]
    t_lo, t_hi = p.t_range or (
        (min(float(t[0]) for t in ts), max(float(t[-1]) for t in ts)) if ts else (0.0, 1.0)
    )
    if t_hi <= t_lo:
        t_hi = t_lo + 1.0
    ys = [s.y[np.isfinite(s.y)] for s in p.series]
    vals = np.concatenate([*ys, [seg.y for seg in p.segments]]) if ys or p.segments else []
    vals = np.asarray(vals, dtype=float)
    y_lo = float(vals.min()) if len(vals) else 0.0
    y_hi = float(vals.max()) if len(vals) else 1.0
    if p.y_min is not None:
        y_lo = min(y_lo, p.y_min)
    if y_hi - y_lo < 1e-9:
        y_lo, y_hi = y_lo - 0.5, y_hi + 0.5
    pad = 0.06 * (y_hi - y_lo)
    y_lo, y_hi = y_lo - (pad if p.y_min is None or y_lo < p.y_min else 0.0), y_hi + pad
    pw, ph = W - LEFT - RIGHT, H - TOP - BOTTOM

    def X(t: float | np.ndarray) -> np.ndarray:
        return LEFT + (np.asarray(t) - t_lo) / (t_hi - t_lo) * pw

    def Y(y: float | np.ndarray) -> np.ndarray:
        return TOP + (1.0 - (np.asarray(y) - y_lo) / (y_hi - y_lo)) * ph

    e = html.escape
    out = [
        f'<svg class="plot" id="plot-{e(p.id)}" data-plot="{e(p.id)}" viewBox="0 0 {W} {H}" '
        f'preserveAspectRatio="xMidYMid meet" role="img" aria-label="{e(p.title)}">',
        f'<text class="title" x="{LEFT}" y="16">{e(p.title)}</text>',
        f'<rect class="frame" x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}"/>',
    ]
    for i, (a, b, name) in enumerate(p.spans):
        xa, xb = float(X(max(a, t_lo))), float(X(min(b, t_hi)))
        if xb > xa:
            shade = "span-a" if i % 2 == 0 else "span-b"
            out.append(
                f'<rect class="{shade}" x="{xa:.1f}" y="{TOP}" width="{xb - xa:.1f}" '
                f'height="{ph}"><title>{e(name)}</title></rect>'
            )
    for v in nice_ticks(y_lo, y_hi):
        y = float(Y(v))
        out.append(f'<line class="grid" x1="{LEFT}" x2="{W - RIGHT}" y1="{y:.1f}" y2="{y:.1f}"/>')
        out.append(
            f'<text class="tick" x="{LEFT - 6}" y="{y + 4:.1f}" text-anchor="end">{_fmt(v)}</text>'
        )
    for v in nice_ticks(t_lo, t_hi, 10):
        x = float(X(v))
        out.append(
            f'<text class="tick" x="{x:.1f}" y="{H - 12}" text-anchor="middle">{_fmt(v)}</text>'
        )
    out.append(f'<text class="tick" x="{W - RIGHT}" y="{H - 1}" text-anchor="end">time (s)</text>')
    out.append(
        f'<text class="ylabel" x="12" y="{TOP + ph / 2:.0f}" '
        f'transform="rotate(-90 12 {TOP + ph / 2:.0f})" text-anchor="middle">'
        f"{e(p.ylabel)}</text>"
    )
    for t, kind, text in p.events:
        if t_lo <= t <= t_hi:
            x = float(X(t))
            c = EVENT_COLOURS.get(kind, "#777")
            out.append(
                f'<line class="event" x1="{x:.1f}" x2="{x:.1f}" y1="{TOP}" '
                f'y2="{TOP + ph}" stroke="{c}"><title>{e(text)}</title></line>'
            )
    for seg in p.segments:
        xa, xb = float(X(max(seg.t0, t_lo))), float(X(min(seg.t1, t_hi)))
        y = float(Y(seg.y))
        out.append(
            f'<line class="limit" x1="{xa:.1f}" x2="{xb:.1f}" y1="{y:.1f}" y2="{y:.1f}" '
            f'stroke="{seg.colour}"><title>{e(seg.label)}</title></line>'
        )
    legend = []
    for i, s in enumerate(p.series):
        c = s.colour or PALETTE[i % len(PALETTE)]
        ok = np.isfinite(s.y)
        t, y = decimate(s.t[ok], s.y[ok])
        pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X(t), Y(y), strict=True))
        if s.markers:
            out.append(f'<g class="series markers" fill="{c}" data-points="{len(t)}">')
            out += [
                f'<circle cx="{a:.1f}" cy="{b:.1f}" r="2"/>'
                for a, b in zip(X(t), Y(y), strict=True)
            ]
            out.append("</g>")
        else:
            out.append(
                f'<polyline class="series" data-points="{len(t)}" fill="none" '
                f'stroke="{c}" points="{pts}"/>'
            )
        legend.append((s.label, c))
    for seg in p.segments:
        if (seg.label.split(":")[0], seg.colour) not in legend:
            legend.append((seg.label.split(":")[0], seg.colour))
    x = W - RIGHT
    for label, c in reversed(legend):
        x -= 14 + 7 * len(label)
        out.append(
            f'<rect x="{x}" y="8" width="10" height="10" fill="{c}"/>'
            f'<text class="legend" x="{x + 13}" y="17">{e(label)}</text>'
        )
    out.append("</svg>")
    return "\n".join(out)


def timeline(
    stages: Sequence[dict], events: Sequence[dict], t_end: float, id: str = "timeline"
) -> str:
    """The stage timeline: one bar per stage (green done, red stopped), event marks."""
    e = html.escape
    h = 92
    pw = W - LEFT - RIGHT
    t_end = max(t_end, 1e-3)

    def X(t: float) -> float:
        return LEFT + t / t_end * pw

    out = [
        f'<svg class="plot" id="plot-{id}" data-plot="{id}" viewBox="0 0 {W} {h}" '
        f'role="img" aria-label="stage timeline">',
        f'<text class="title" x="{LEFT}" y="16">Stages and guard events</text>',
    ]
    for i, st in enumerate(stages):
        a, b = X(float(st["t_start_s"])), X(float(st["t_end_s"]))
        ok = st.get("outcome") == "done"
        cls = "stage-done" if ok else "stage-stopped"
        tip = (
            f"{st['name']} ({st.get('kind', '')}): {st.get('outcome')}, "
            f"{st['t_start_s']:.3f}-{st['t_end_s']:.3f} s"
        )
        y = 26 if i % 2 == 0 else 30
        out.append(
            f'<rect class="stage {cls}" x="{a:.1f}" y="{y}" width="{max(b - a, 1):.1f}" '
            f'height="26"><title>{e(tip)}</title></rect>'
        )
        if b - a > 7 * len(st["name"]) * 0.8:
            out.append(
                f'<text class="stage-label" x="{(a + b) / 2:.1f}" y="{y + 17}" '
                f'text-anchor="middle">{e(st["name"])}</text>'
            )
    for ev in events:
        if ev["kind"] == "stage_start":
            continue
        x = X(float(ev["t_s"]))
        c = EVENT_COLOURS.get(ev["kind"], "#777")
        tip = f"{ev['t_s']:.3f} s {ev['stage']}: {ev['kind']} {ev.get('guard', '')} " + (
            f"= {ev['value']:.4g}" if ev.get("guard") else ""
        )
        out.append(
            f'<path class="event-mark" d="M{x:.1f},62 l-5,9 h10 z" fill="{c}">'
            f"<title>{e(tip.strip())}</title></path>"
        )
    for v in nice_ticks(0.0, t_end, 10):
        out.append(
            f'<text class="tick" x="{X(v):.1f}" y="{h - 6}" text-anchor="middle">{_fmt(v)}</text>'
        )
    out.append("</svg>")
    return "\n".join(out)
