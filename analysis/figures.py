"""The report's figures as SVG text: the paper's Figure 2 and Figure 4 layouts.

Plain string building (no plotting library at run time): every element
carries a class and data attributes, so tests and readers can find a
condition's curve or bar in the markup.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from html import escape
from typing import Any

from analysis.curves import POOLED

PALETTE = ["#1f5fbf", "#e0701a", "#1d7a3a", "#b3261e", "#5a6472", "#c2185b"]
# The paper draws the Stackelberg robot gray and Belief Entropy purple.
NAMED = {
    "stackelberg": "#7f7f7f",
    "belief-entropy": "#8e44ad",
    "noise": "#1f5fbf",
    "state-entropy": "#e0701a",
}
INK, MUTED, GRID = "#1d232b", "#5a6472", "#e3e6ea"


def colors(conditions: Iterable[str]) -> dict[str, str]:
    out, spare = {}, iter(PALETTE * 4)
    for c in conditions:
        out[c] = NAMED.get(c) or next(spare)
    return out


def _attrs(**attrs: Any) -> str:
    return " ".join(
        f'{k.rstrip("_").replace("_", "-")}="{escape(str(v))}"' for k, v in attrs.items()
    )


def _tag(name: str, body: str = "", **attrs: Any) -> str:
    if name == "svg":  # standalone-ready: the files written from these open on their own
        attrs = {"xmlns": "http://www.w3.org/2000/svg", **attrs}
    return f"<{name} {_attrs(**attrs)}>{body}</{name}>" if body else f"<{name} {_attrs(**attrs)}/>"


def _figure(label: str, parts: list[str], width: float, height: float, **attrs: Any) -> str:
    """A standalone SVG image of ``parts`` that a screen reader names by ``label``."""
    return _tag(
        "svg", _tag("title", escape(label)) + "".join(parts),
        viewBox=f"0 0 {width:.0f} {height:.0f}", role="img", aria_label=label, **attrs,
    )  # fmt: skip


def _text(x: float, y: float, s: str, size: int = 11, anchor: str = "start", **attrs: Any) -> str:
    return _tag(
        "text",
        escape(s),
        x=f"{x:.1f}",
        y=f"{y:.1f}",
        font_size=size,
        text_anchor=anchor,
        fill=attrs.pop("fill", INK),
        **attrs,
    )


def _ticks(lo: float, hi: float, n: int = 4) -> list[float]:
    span = hi - lo or 1.0
    step = 10 ** math.floor(math.log10(span / n))
    for m in (1, 2, 2.5, 5, 10):
        if span / (m * step) <= n:
            step *= m
            break
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step + 1e-9) + 1)]


def _y_axis(
    ylim: tuple[float, float],
    Y: Callable[[float], float],
    m: dict[str, float],
    width: float,
    height: float,
    label: str,
) -> list[str]:
    """Grid lines with their values, and the axis label turned on its side."""
    parts = []
    for v in _ticks(*ylim):
        y = f"{Y(v):.1f}"
        parts.append(_tag("line", x1=m["l"], x2=width - m["r"], y1=y, y2=y, stroke=GRID))
        parts.append(_text(m["l"] - 5, Y(v) + 4, f"{v:g}", 10, "end", fill=MUTED))
    cy = (m["t"] + height - m["b"]) / 2
    parts.append(_text(12, cy, label, 11, "middle", transform=f"rotate(-90 12 {cy:.1f})"))
    return parts


def line_panel(
    rows: Sequence[dict[str, Any]],
    mean: str,
    se: str,
    title: str,
    ylabel: str,
    palette: dict[str, str],
    ylim: tuple[float, float] | None = None,
    width: int = 300,
    height: int = 220,
    key: str = "",
) -> str:
    """Lines of ``mean`` by interaction, one per condition, with ±1 SE bands."""
    m = {"l": 46, "r": 10, "t": 26, "b": 36}
    xs = [r["interaction"] for r in rows] or [1, 2]
    x0, x1 = min(xs), max(max(xs), min(xs) + 1)
    if ylim is None:
        lo = min((r[mean] - (r[se] or 0) for r in rows), default=0.0)
        hi = max((r[mean] + (r[se] or 0) for r in rows), default=1.0)
        lo, hi = min(0.0, lo), hi if hi > lo else lo + 1
        ylim = (lo, hi * 1.05)

    def X(i: float) -> float:
        return m["l"] + (i - x0) / (x1 - x0) * (width - m["l"] - m["r"])

    def Y(v: float) -> float:
        return m["t"] + (1 - (v - ylim[0]) / (ylim[1] - ylim[0])) * (height - m["t"] - m["b"])

    parts = [_text(m["l"], 16, title, 13, font_weight=600)]
    parts += _y_axis(ylim, Y, m, width, height, ylabel)
    for i in _ticks(x0, x1, 6):
        if float(i).is_integer():
            parts.append(_text(X(i), height - m["b"] + 14, f"{int(i)}", 10, "middle", fill=MUTED))
    parts.append(_text((m["l"] + width - m["r"]) / 2, height - 6, "interaction", 11, "middle"))
    for condition, color in palette.items():
        own = sorted(
            (r for r in rows if r["condition"] == condition), key=lambda r: r["interaction"]
        )
        if not own:
            continue
        up = [f"{X(r['interaction']):.1f},{Y(r[mean] + (r[se] or 0)):.1f}" for r in own]
        down = [f"{X(r['interaction']):.1f},{Y(r[mean] - (r[se] or 0)):.1f}" for r in own][::-1]
        parts.append(
            _tag(
                "polygon",
                points=" ".join(up + down),
                fill=color,
                fill_opacity=0.15,
                class_="band",
                data_condition=condition,
            )
        )
        line = " ".join(f"{X(r['interaction']):.1f},{Y(r[mean]):.1f}" for r in own)
        parts.append(
            _tag(
                "polyline",
                points=line,
                fill="none",
                stroke=color,
                stroke_width=2,
                class_="curve",
                data_condition=condition,
            )
        )
    label = f"{title}: {ylabel} by interaction"
    return _figure(label, parts, width, height, class_="panel", data_panel=key or title)


def legend(palette: dict[str, str]) -> str:
    items = "".join(
        f'<span class="key"><span class="swatch" style="background:{c}"></span>{escape(n)}</span>'
        for n, c in palette.items()
    )
    return f'<p class="legend">{items}</p>'


def figure2(results: dict[str, Any], titles: dict[str, str]) -> str:
    """Top row: pass % by interaction per setting and averaged; bottom: lane progress (m)."""
    palette = colors(results["summary"]["conditions"])
    settings = results["summary"]["settings"] + (
        [POOLED] if len(results["summary"]["settings"]) > 1 else []
    )
    name = {**titles, POOLED: "Average across settings"}
    top = [
        line_panel(
            [r for r in results["pass_by_interaction"] if r["setting"] == s],
            "pass_pct",
            "se_pct",
            name.get(s, s),
            "pass %",
            palette,
            (0, 100),
            key=f"pass-{s}",
        )
        for s in settings
    ]
    bottom = [
        line_panel(
            [r for r in results["progress_by_interaction"] if r["setting"] == s],
            "mean",
            "se",
            name.get(s, s),
            "lane progress (m)",
            palette,
            key=f"progress-{s}",
        )
        for s in settings
    ]
    return (
        legend(palette)
        + f'<div class="row" data-row="pass">{"".join(top)}</div>'
        + f'<div class="row" data-row="progress">{"".join(bottom)}</div>'
    )


def bars(
    rows: Sequence[dict[str, Any]],
    posthoc: Sequence[dict[str, Any]],
    palette: dict[str, str],
    ylabel: str = "average lane progress (m)",
    measure: str = "lane progress",
) -> str:
    """Grouped bars of mean ± SE per group and condition; * over pairs whose ``pvalue_adj``
    (Holm-corrected) is below .05. ``measure`` names what the bars average, in the label."""
    groups = list(dict.fromkeys(r["group"] for r in rows))
    conditions = [c for c in palette if any(r["condition"] == c for r in rows)]
    bw, gap = 22, 26
    gw = bw * len(conditions) + gap
    m = {"l": 52, "r": 10, "t": 24, "b": 44}
    sig = [c for c in posthoc if c["pvalue_adj"] < 0.05]
    per_group = {g: sum(1 for c in sig if c["group"] == g) for g in groups}
    width = max(360, m["l"] + m["r"] + gw * max(1, len(groups)))
    gap = (width - m["l"] - m["r"]) / max(1, len(groups)) - bw * len(conditions)
    gw = bw * len(conditions) + gap
    brackets = 14 * max(per_group.values(), default=0)  # room above the bars for the marks
    height = 260 + brackets
    top = max((r["mean"] + (r["se"] or 0) for r in rows), default=1.0) or 1.0
    ylim = (0.0, top * 1.08)

    def Y(v: float) -> float:
        return m["t"] + brackets + (1 - v / ylim[1]) * (height - m["t"] - m["b"] - brackets)

    parts = _y_axis(ylim, Y, m, width, height, ylabel)
    centre: dict[tuple[str, str], tuple[float, float]] = {}
    for gi, g in enumerate(groups):
        gx = m["l"] + gap / 2 + gi * gw
        name = "all settings" if g == POOLED else g
        parts.append(_text(gx + bw * len(conditions) / 2, height - m["b"] + 16, name, 11, "middle"))
        for ci, c in enumerate(conditions):
            r = next((r for r in rows if r["group"] == g and r["condition"] == c), None)
            if r is None:
                continue
            x = gx + ci * bw
            parts.append(
                _tag(
                    "rect",
                    x=f"{x:.1f}",
                    y=f"{Y(r['mean']):.1f}",
                    width=bw - 3,
                    height=f"{Y(0) - Y(r['mean']):.1f}",
                    fill=palette[c],
                    class_="bar",
                    data_group=g,
                    data_condition=c,
                    data_mean=f"{r['mean']:.4f}",
                )
            )
            if r["se"]:
                cx = x + (bw - 3) / 2
                parts.append(
                    _tag(
                        "line",
                        x1=f"{cx:.1f}",
                        x2=f"{cx:.1f}",
                        y1=f"{Y(r['mean'] - r['se']):.1f}",
                        y2=f"{Y(r['mean'] + r['se']):.1f}",
                        stroke=INK,
                    )
                )
            centre[(g, c)] = (x + (bw - 3) / 2, Y(r["mean"] + (r["se"] or 0)))
        for k, c in enumerate(s for s in sig if s["group"] == g):
            if (g, c["a"]) not in centre or (g, c["b"]) not in centre:
                continue
            (xa, _), (xb, _) = centre[(g, c["a"])], centre[(g, c["b"])]
            y = m["t"] + 4 + 14 * k
            parts.append(
                _tag(
                    "path",
                    d=f"M{xa:.1f},{y + 6:.1f} V{y:.1f} H{xb:.1f} V{y + 6:.1f}",
                    fill="none",
                    stroke=INK,
                    class_="significance",
                    data_a=c["a"],
                    data_b=c["b"],
                    data_group=g,
                )
            )
            parts.append(_text((xa + xb) / 2, y - 1, "*", 13, "middle"))
    label = f"Average {measure} per {('group and ' if len(groups) > 1 else '')}robot"
    return _figure(label, parts, width, height, class_="bars")


def trajectory_svg(ex: dict[str, Any], palette: dict[str, str]) -> tuple[str, str]:
    """One example's road and both agents' paths, 300 high: (svg, label).

    ``ex``: {"condition", "label", "scenario" (Scenario.to_dict), "states" [[x, y], ...]
    per step and agent}. The robot's path is drawn in the condition's colour, the human's dark.
    """
    sc = ex["scenario"]
    W, H = sc["world"]
    # The road's bounding box, so a highway is not a sliver in a square of grass.
    xs = [
        p for r in sc["drivable"] if r["kind"] == "rect" for p in (r["params"][0], r["params"][2])
    ]
    x0, x1 = (min(xs), max(xs)) if xs else (0.0, W)
    x0, x1 = x0 - 4.0, x1 + 4.0
    s = 300 / H
    w = (x1 - x0) * s
    parts = [_tag("rect", x=0, y=0, width=f"{w:.1f}", height=300, fill="#7aa65a")]
    for r in sc["drivable"]:
        p = r["params"]
        if r["kind"] == "rect":
            parts.append(
                _tag(
                    "rect",
                    x=f"{(p[0] - x0) * s:.1f}",
                    y=f"{(H - p[3]) * s:.1f}",
                    width=f"{(p[2] - p[0]) * s:.1f}",
                    height=f"{(p[3] - p[1]) * s:.1f}",
                    fill="#5b5f66",
                )
            )
    for mark in sc["lane_marks"]:
        pts = " ".join(f"{(x - x0) * s:.1f},{(H - y) * s:.1f}" for x, y in mark["points"])
        parts.append(
            _tag(
                "polyline",
                points=pts,
                fill="none",
                stroke="#f4f4f4",
                stroke_width=1,
                stroke_dasharray="6 6" if mark["dashed"] else "none",
            )
        )
    for agent, color in ((0, palette.get(ex["condition"], INK)), (1, "#1d232b")):
        pts = " ".join(
            f"{(st[agent][0] - x0) * s:.1f},{(H - st[agent][1]) * s:.1f}" for st in ex["states"]
        )
        parts.append(
            _tag(
                "polyline",
                points=pts,
                fill="none",
                stroke=color,
                stroke_width=2.5,
                class_="path",
                data_agent="robot" if agent == 0 else "human",
            )
        )
    label = f"{ex['condition']}: {ex['label']}"
    return _figure(label, parts, w, 300, class_="trajectory", data_condition=ex["condition"]), label


def trajectories(examples: Sequence[dict[str, Any]], palette: dict[str, str]) -> str:
    """Top-down example interactions as HTML figures with captions."""
    out = []
    for ex in examples:
        svg, label = trajectory_svg(ex, palette)
        out.append(
            f"<figure class='example'>{svg}<figcaption>{escape(label)}</figcaption></figure>"
        )
    return "".join(out)


def _size(svg: str) -> tuple[float, float]:
    """Width and height of one of our SVGs, from its ``viewBox="0 0 W H"``."""
    match = re.search(r'viewBox="0 0 ([0-9.]+) ([0-9.]+)"', svg)
    if match is None:
        raise ValueError("an SVG piece needs a viewBox starting at 0 0")
    return float(match[1]), float(match[2])


def composed(
    pieces: Sequence[str],
    captions: Sequence[str] = (),
    palette: dict[str, str] | None = None,
    title: str = "",
) -> str:
    """One standalone SVG: a title and colour key on top, the pieces side by side at their
    own sizes below it, each with its caption underneath."""
    top = 40.0 if (title or palette) else 0.0
    x, parts = 0.0, []
    sizes = [_size(svg) for svg in pieces]
    height = max((h for _, h in sizes), default=0.0)
    if title:
        parts.append(_text(2, 14, title, 13, font_weight=600))
    kx = 2.0
    for name, color in (palette or {}).items():
        parts.append(_tag("rect", x=f"{kx:.1f}", y=24, width=10, height=10, fill=color))
        parts.append(_text(kx + 14, 33, name, 11))
        kx += 24 + 7 * len(name)
    for i, (svg, (w, h)) in enumerate(zip(pieces, sizes, strict=True)):
        place = f'<svg x="{x:.1f}" y="{top:.1f}" width="{w:.1f}" height="{h:.1f}" '
        parts.append(svg.replace("<svg ", place, 1))
        if i < len(captions) and captions[i]:
            parts.append(_text(x + w / 2, top + height + 14, captions[i], 10, "middle"))
        x += w + 12
    size = f"0 0 {x:.0f} {top + height + 22:.0f}"
    return _tag("svg", "".join(parts), viewBox=size, role="img", aria_label=title or "figure")


def figure4(results: dict[str, Any], examples: Sequence[dict[str, Any]] = ()) -> str:
    """Left: example interactions (when given); right: average lane progress per robot."""
    palette = colors(results["summary"]["conditions"])
    left = (
        f'<div class="examples">{trajectories(examples, palette)}</div>'
        if examples
        else '<p class="muted">Example trajectories are drawn when the report reads the '
        "database (<code>--db</code>), which can re-simulate stored trials.</p>"
    )
    right = bars(results["progress_by_condition"], results["posthoc"], palette)
    return legend(palette) + f'<div class="row fig4">{left}<div>{right}</div></div>'


def heatmap(
    cells: Sequence[dict[str, Any]], x_key: str, y_key: str | None, value: str, title: str
) -> str:
    """A grid of parameter cells shaded by ``value`` (a share, 0..1), each labelled with it.

    ``cells`` carry the parameters and the value; ``y_key`` None draws one row.
    """
    xs = sorted({c[x_key] for c in cells}, key=_order)
    ys = sorted({c[y_key] for c in cells}, key=_order) if y_key else [None]
    cw, ch, left, top = 64, 34, 90, 44
    # Wide enough for the title too (about 7.5 px a character at 13 px, bold).
    width = max(left + cw * len(xs) + 16, round(16 + 7.5 * len(title)))
    height = top + ch * len(ys) + 44
    parts = [_text(8, 20, title, 13, weight="bold")]
    for i, x in enumerate(xs):
        parts.append(
            _text(left + cw * i + cw / 2, top + ch * len(ys) + 16, f"{x}", anchor="middle")
        )
    parts.append(_text(left + cw * len(xs) / 2, height - 6, x_key, anchor="middle", fill=MUTED))
    for j, y in enumerate(ys):
        if y_key:
            parts.append(_text(left - 8, top + ch * j + ch / 2 + 4, f"{y}", anchor="end"))
    if y_key:
        parts.append(_text(8, top - 8, y_key, fill=MUTED))
    for c in cells:
        i, j = xs.index(c[x_key]), ys.index(c[y_key] if y_key else None)
        v = c[value]
        shade = GRID if v is None else _blend(float(v))
        label = "n/a" if v is None else f"{float(v):.2f}"
        parts.append(
            _tag(
                "rect",
                x=left + cw * i,
                y=top + ch * j,
                width=cw - 2,
                height=ch - 2,
                fill=shade,
                class_="cell",
                data_value=label,
            )
        )
        ink = "#ffffff" if v is not None and float(v) > 0.6 else INK
        parts.append(_text(left + cw * i + cw / 2 - 1, top + ch * j + ch / 2 + 4, label,
                           anchor="middle", fill=ink))  # fmt: skip
    body = "".join(parts)
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" '
        f'class="heatmap" role="img" aria-label="{escape(title)}">{body}</svg>'
    )


def _order(v: Any) -> tuple[int, float | str]:
    """Numbers in order, infinity last, anything else after."""
    try:
        return (0, float(v))
    except (TypeError, ValueError):
        return (1, str(v))


def _blend(v: float) -> str:
    """White (0) to the paper's purple (1)."""
    lo, hi = (255, 255, 255), (0x8E, 0x44, 0xAD)
    r, g, b = (round(a + (b_ - a) * min(max(v, 0.0), 1.0)) for a, b_ in zip(lo, hi, strict=True))
    return f"#{r:02x}{g:02x}{b:02x}"


def power_curve(
    points: Sequence[dict[str, Any]],
    title: str,
    paper_n: int | None = None,
    width: int = 420,
    height: int = 280,
) -> str:
    """Detection rate by n with its 95% interval as a band, the analytic power dashed where
    there is one, 0.8 and alpha as reference lines and the paper's n marked. ``points``:
    rows of ``analysis.power.rates`` (``n``, ``rate``, ``ci``, ``analytic``)."""
    m = {"l": 46, "r": 14, "t": 28, "b": 40}
    rows = sorted(points, key=lambda r: r["n"])
    ns = [r["n"] for r in rows] + ([paper_n] if paper_n else [])
    x0, x1 = min(ns), max(max(ns), min(ns) + 1)

    def X(n: float) -> float:
        return m["l"] + (n - x0) / (x1 - x0) * (width - m["l"] - m["r"])

    def Y(v: float) -> float:
        return m["t"] + (1 - v) * (height - m["t"] - m["b"])

    parts = [_text(m["l"], 17, title, 13, font_weight=600)]
    parts += _y_axis((0.0, 1.0), Y, m, width, height, "detection rate")
    for n in sorted({r["n"] for r in rows}):
        parts.append(_text(X(n), height - m["b"] + 14, str(n), 10, "middle", fill=MUTED))
    parts.append(_text((m["l"] + width - m["r"]) / 2, height - 8, "n per condition", 11, "middle"))
    for level, label in ((0.8, "0.8"), (0.05, "\N{GREEK SMALL LETTER ALPHA}")):
        y = f"{Y(level):.1f}"
        parts.append(_tag("line", x1=m["l"], x2=width - m["r"], y1=y, y2=y, stroke=MUTED,
                          stroke_dasharray="2 3"))  # fmt: skip
        parts.append(_text(width - m["r"] - 2, Y(level) - 3, label, 9, "end", fill=MUTED))
    if paper_n:
        x = f"{X(paper_n):.1f}"
        parts.append(_tag("line", x1=x, x2=x, y1=m["t"], y2=height - m["b"], stroke="#b3261e"))
        parts.append(_text(X(paper_n) + 3, height - m["b"] - 22, f"paper's n = {paper_n}", 10,
                           fill="#b3261e"))  # fmt: skip
    up = [f"{X(r['n']):.1f},{Y(r['ci'][1]):.1f}" for r in rows]
    down = [f"{X(r['n']):.1f},{Y(r['ci'][0]):.1f}" for r in rows][::-1]
    color = PALETTE[0]
    parts.append(_tag("polygon", points=" ".join(up + down), fill=color, fill_opacity=0.18,
                      class_="band"))  # fmt: skip
    line = " ".join(f"{X(r['n']):.1f},{Y(r['rate']):.1f}" for r in rows)
    parts.append(_tag("polyline", points=line, fill="none", stroke=color, stroke_width=2,
                      class_="curve"))  # fmt: skip
    for r in rows:
        parts.append(_tag("circle", cx=f"{X(r['n']):.1f}", cy=f"{Y(r['rate']):.1f}", r=3,
                          fill=color))  # fmt: skip
    exact = [r for r in rows if r.get("analytic") is not None]
    if exact:
        line = " ".join(f"{X(r['n']):.1f},{Y(r['analytic']):.1f}" for r in exact)
        parts.append(_tag("polyline", points=line, fill="none", stroke=INK, stroke_width=1.5,
                          stroke_dasharray="5 4", class_="analytic"))  # fmt: skip
        parts.append(_text(width - m["r"] - 2, Y(0.3) + 12, "dashed: analytic power", 10, "end",
                           fill=MUTED))  # fmt: skip
    # Bottom right: a power curve rises, so that corner is the one it leaves empty.
    parts.append(_text(width - m["r"] - 2, Y(0.3), "simulated, 95% interval shaded", 10, "end",
                       fill=MUTED))  # fmt: skip
    return _figure(f"{title}: detection rate by n", parts, width, height, class_="power",
                   font_family="system-ui, sans-serif")  # fmt: skip
