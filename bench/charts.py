"""Small PNG charts drawn with OpenCV (matplotlib is not a dependency): markers, dashed
lines and a line-chart panel with log axes. Images are RGB uint8 (M, N, 3)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import cv2
import numpy as np

INK = (30, 30, 30)
GREY = (150, 150, 150)
LIGHT = (232, 232, 232)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def text(canvas: np.ndarray, words: str, origin: tuple[int, int], scale: float = 0.45,
         colour=INK) -> None:
    cv2.putText(canvas, words, origin, FONT, scale, colour, 1, cv2.LINE_AA)


def marker(canvas: np.ndarray, centre: tuple[int, int], shape: str, colour,
           size: int = 7) -> None:
    """A filled marker with a dark outline: circle, square, triangle or (else) diamond."""
    x, y = centre
    if shape == "circle":
        cv2.circle(canvas, centre, size, colour, -1, cv2.LINE_AA)
        cv2.circle(canvas, centre, size, INK, 1, cv2.LINE_AA)
        return
    if shape == "square":
        points = [(x - size, y - size), (x + size, y - size), (x + size, y + size),
                  (x - size, y + size)]
    elif shape == "triangle":
        points = [(x, y - size - 1), (x + size + 1, y + size), (x - size - 1, y + size)]
    else:
        points = [(x, y - size - 1), (x + size + 1, y), (x, y + size + 1), (x - size - 1, y)]
    polygon = np.array(points, np.int32)
    cv2.fillPoly(canvas, [polygon], colour, cv2.LINE_AA)
    cv2.polylines(canvas, [polygon], True, INK, 1, cv2.LINE_AA)


def dashed(canvas: np.ndarray, start: tuple[int, int], end: tuple[int, int], colour,
           dash: int = 8) -> None:
    (x0, y0), (x1, y1) = start, end
    length = math.hypot(x1 - x0, y1 - y0)
    for i in range(0, int(length), 2 * dash):
        a, b = i / length, min(i + dash, length) / length
        p = (round(x0 + a * (x1 - x0)), round(y0 + a * (y1 - y0)))
        q = (round(x0 + b * (x1 - x0)), round(y0 + b * (y1 - y0)))
        cv2.line(canvas, p, q, colour, 1, cv2.LINE_AA)


class Series(NamedTuple):
    """One line of a panel: ``values[i]`` at ``xs[i]`` (None: no point)."""

    label: str
    colour: tuple[int, int, int]
    values: Sequence[float | None]
    shape: str = "circle"
    dashed: bool = False


def _log_ticks(lo: float, hi: float) -> list[float]:
    """1, 2, 5 x 10^k between 10^lo and 10^hi."""
    ticks = [m * 10.0**k for k in range(math.floor(lo), math.ceil(hi) + 1) for m in (1, 2, 5)]
    return [t for t in ticks if lo - 1e-9 <= math.log10(t) <= hi + 1e-9]


def log_panel(canvas: np.ndarray, box: tuple[int, int, int, int], xs: Sequence[float],
              series: Sequence[Series], *, title: str, x_label: str, y_label: str,
              legend_width: int = 180) -> None:
    """Draw a log-log line chart of ``series`` against ``xs`` inside ``box`` =
    (left, top, right, bottom) of ``canvas``, with x ticks at ``xs`` and the legend in the
    right ``legend_width`` px of the box."""
    left, top, right, bottom = box
    x0, x1, y0, y1 = left + 55, right - legend_width - 10, bottom - 45, top + 30
    values = [v for s in series for v in s.values if v is not None and v > 0]
    lx = [math.log2(x) for x in xs]
    ly_lo = math.floor(math.log10(min(values)) * 2) / 2
    ly_hi = math.ceil(math.log10(max(values)) * 2) / 2
    pad = 0.25 * (lx[-1] - lx[0]) / max(1, len(xs) - 1)

    def px(x: float, y: float) -> tuple[int, int]:
        fx = (math.log2(x) - lx[0] + pad) / (lx[-1] - lx[0] + 2 * pad)
        fy = (math.log10(y) - ly_lo) / (ly_hi - ly_lo)
        return round(x0 + fx * (x1 - x0)), round(y0 - fy * (y0 - y1))

    for tick in _log_ticks(ly_lo, ly_hi):
        _, y = px(xs[0], tick)
        cv2.line(canvas, (x0, y), (x1, y), LIGHT, 1)
        label = f"{tick:g}"
        text(canvas, label, (x0 - 8 - 8 * len(label), y + 5), 0.42)
    for x in xs:
        cx, _ = px(x, 10**ly_lo)
        cv2.line(canvas, (cx, y0), (cx, y1), LIGHT, 1)
        text(canvas, f"{x:g}", (cx - 4 * len(f"{x:g}"), y0 + 20), 0.42)
    cv2.rectangle(canvas, (x0, y1), (x1, y0), INK, 1)
    text(canvas, title, (x0, top + 18), 0.5)
    text(canvas, x_label, ((x0 + x1) // 2 - 4 * len(x_label), bottom - 8), 0.45)
    label = np.full((20, 8 * len(y_label) + 8, 3), 255, np.uint8)
    text(label, y_label, (4, 15), 0.45)
    label = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)
    mid = (y0 + y1) // 2 - label.shape[0] // 2
    canvas[mid : mid + label.shape[0], left : left + label.shape[1]] = label
    for s in series:
        points = [px(x, v) for x, v in zip(xs, s.values, strict=True) if v is not None and v > 0]
        for p, q in zip(points, points[1:], strict=False):
            if s.dashed:
                dashed(canvas, p, q, s.colour, 5)
            else:
                cv2.line(canvas, p, q, s.colour, 2, cv2.LINE_AA)
        if not s.dashed:
            for p in points:
                marker(canvas, p, s.shape, s.colour, 4)
    lx, ly = x1 + 12, y1 + 8
    for s in series:
        if s.dashed:
            dashed(canvas, (lx, ly), (lx + 20, ly), s.colour, 4)
        else:
            cv2.line(canvas, (lx, ly), (lx + 20, ly), s.colour, 2, cv2.LINE_AA)
            marker(canvas, (lx + 10, ly), s.shape, s.colour, 4)
        text(canvas, s.label, (lx + 28, ly + 5), 0.42)
        ly += 18
