"""Small PNG charts drawn with Pillow (no plotting library needed)."""

from __future__ import annotations

import numpy as np

__all__ = ["bar_chart", "line_chart", "axis_range", "reliability_chart"]

_COLOURS = [(40, 90, 200), (220, 120, 30), (40, 160, 70), (190, 50, 50), (120, 80, 170), (90, 90, 90)]


def axis_range(values: list[float | None], lo: float, hi: float, step: float = 10.0) -> tuple[float, float]:
    """The y-axis range: ``[lo, hi]`` widened, in whole ``step``s, to hold every value.

    A value outside the preferred range widens the axis instead of being drawn at its
    edge (a 40 % accuracy on an axis from 50 % is drawn at 40 %, not at 50 %).
    """
    vals = [float(v) for v in values if v is not None]
    if vals:
        lo = min(lo, step * np.floor(min(vals) / step))
        hi = max(hi, step * np.ceil(max(vals) / step))
    if hi <= lo:
        hi = lo + step
    return lo, hi


def _canvas(w: int, h: int, title: str):
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("RGB", (w, h), (255, 255, 255))
    d = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    d.text((10, 6), title, fill=(0, 0, 0), font=font)
    return img, d, font


def _axes(d, font, box: tuple[float, float, float, float], yrange: tuple[float, float], ylabel: str) -> None:
    """The y axis with six ticks and grid lines over ``yrange`` (ymin, ymax) and the x
    axis, in the plot area ``box`` (x0, y0, x1, y1) [px] (top left, bottom right)."""
    x0, y0, x1, y1 = box
    ymin, ymax = yrange
    d.line([(x0, y0), (x0, y1), (x1, y1)], fill=(0, 0, 0))
    for k in range(6):
        v = ymin + (ymax - ymin) * k / 5
        y = y1 - (y1 - y0) * k / 5
        d.line([(x0 - 4, y), (x0, y)], fill=(0, 0, 0))
        d.line([(x0, y), (x1, y)], fill=(230, 230, 230))
        d.text((x0 - 40, y - 6), f"{v:.0f}", fill=(0, 0, 0), font=font)
    d.text((6, y0 - 16), ylabel, fill=(0, 0, 0), font=font)


def bar_chart(
    groups: list[str],
    series: dict[str, list[float | None]],
    errors: dict[str, list[tuple[float, float] | None]],
    title: str,
    ylabel: str = "%",
    ymax: float = 100.0,
) -> np.ndarray:
    """Grouped bars with optional (low, high) error bars; values in [0, ymax]."""
    w, h = 120 + 110 * len(groups) * max(1, len(series)) // 2 + 160, 360
    img, d, font = _canvas(w, h, title)
    x0, y0, x1, y1 = 60, 40, w - 150, h - 50
    ymin, ymax = axis_range([v for vals in series.values() for v in vals], 0.0, ymax)
    _axes(d, font, (x0, y0, x1, y1), (ymin, ymax), ylabel)
    gw = (x1 - x0) / len(groups)
    bw = gw * 0.8 / max(1, len(series))

    def Y(v: float) -> float:
        return y1 - (y1 - y0) * (v - ymin) / (ymax - ymin)

    for gi, g in enumerate(groups):
        d.text((x0 + gi * gw + 4, y1 + 6), g, fill=(0, 0, 0), font=font)
        for si, (name, vals) in enumerate(series.items()):
            v = vals[gi]
            if v is None:
                continue
            bx = x0 + gi * gw + gw * 0.1 + si * bw
            col = _COLOURS[si % len(_COLOURS)]
            d.rectangle([bx, Y(v), bx + bw - 2, Y(ymin)], fill=col)
            d.text((bx, Y(v) - 12), f"{v:.1f}", fill=(0, 0, 0), font=font)
            e = errors.get(name, [None] * len(groups))[gi]
            if e is not None:
                cx = bx + bw / 2 - 1
                d.line([(cx, Y(e[0])), (cx, Y(e[1]))], fill=(0, 0, 0), width=2)
                d.line([(cx - 4, Y(e[0])), (cx + 4, Y(e[0]))], fill=(0, 0, 0))
                d.line([(cx - 4, Y(e[1])), (cx + 4, Y(e[1]))], fill=(0, 0, 0))
    for si, name in enumerate(series):
        d.rectangle([w - 140, 50 + 18 * si, w - 128, 62 + 18 * si], fill=_COLOURS[si % len(_COLOURS)])
        d.text((w - 122, 50 + 18 * si), name, fill=(0, 0, 0), font=font)
    return np.asarray(img)


def line_chart(
    xs: list[int],
    series: dict[str, list[float | None]],
    title: str,
    xlabel: str,
    ylabel: str = "%",
    ymin: float = 0.0,
    ymax: float = 100.0,
) -> np.ndarray:
    """Lines with markers; None values are skipped. The y axis spans [ymin, ymax],
    widened to hold every value (see :func:`axis_range`)."""
    ymin, ymax = axis_range([v for vals in series.values() for v in vals], ymin, ymax)
    w, h = 560, 360
    img, d, font = _canvas(w, h, title)
    x0, y0, x1, y1 = 60, 40, w - 170, h - 50
    _axes(d, font, (x0, y0, x1, y1), (ymin, ymax), ylabel)

    def X(x: float) -> float:
        return x0 + (x1 - x0) * (x - xs[0] + 0.5) / (xs[-1] - xs[0] + 1)

    def Y(v: float) -> float:
        return y1 - (y1 - y0) * (v - ymin) / (ymax - ymin)

    for x in xs:
        d.text((X(x) - 3, y1 + 6), str(x), fill=(0, 0, 0), font=font)
    d.text(((x0 + x1) / 2 - 20, y1 + 22), xlabel, fill=(0, 0, 0), font=font)
    for si, (name, vals) in enumerate(series.items()):
        col = _COLOURS[si % len(_COLOURS)]
        pts = [(X(x), Y(v)) for x, v in zip(xs, vals) if v is not None]
        if len(pts) > 1:
            d.line(pts, fill=col, width=2)
        for p in pts:
            d.ellipse([p[0] - 3, p[1] - 3, p[0] + 3, p[1] + 3], fill=col)
        d.rectangle([w - 160, 50 + 18 * si, w - 148, 62 + 18 * si], fill=col)
        d.text((w - 142, 50 + 18 * si), name, fill=(0, 0, 0), font=font)
    return np.asarray(img)


def reliability_chart(bins: list[dict], title: str) -> np.ndarray:
    """A reliability diagram: per confidence bin (dicts with ``lo``, ``hi``, ``n``,
    ``accuracy``) a bar of its accuracy, the diagonal of perfect calibration, and the
    number of predictions above each bar; both axes in %."""
    w, h = 560, 360
    img, d, font = _canvas(w, h, title)
    x0, y0, x1, y1 = 60, 40, w - 40, h - 50
    _axes(d, font, (x0, y0, x1, y1), (0.0, 100.0), "accuracy %")

    def X(v: float) -> float:
        return x0 + (x1 - x0) * v

    def Y(v: float) -> float:
        return y1 - (y1 - y0) * v

    for b in bins:
        if b["n"] and b["accuracy"] is not None:
            d.rectangle([X(b["lo"]) + 2, Y(b["accuracy"]), X(b["hi"]) - 2, y1], fill=_COLOURS[0])
            d.text((X(b["lo"]) + 4, Y(b["accuracy"]) - 14), str(b["n"]), fill=(0, 0, 0), font=font)
    d.line([(X(0), Y(0)), (X(1), Y(1))], fill=(120, 120, 120), width=1)
    for t in range(0, 11, 2):
        d.text((X(t / 10) - 8, y1 + 6), f"{t * 10}", fill=(0, 0, 0), font=font)
    d.text(((x0 + x1) / 2 - 50, y1 + 22), "confidence %", fill=(0, 0, 0), font=font)
    return np.asarray(img)
