"""The box found by its known size when a shoe leans on it as high as its rim.

The depth detector traces the rim in the band of its height and takes the hull of what it finds.
A shoe against the box whose top is as high as the rim (a 10 cm section on its side against an 11 cm
box) puts its own pixels in that band, the hull is no rectangle, and the box is "not found": on
the camera's packing frames of seeds 9200-9219 that ended 18 of 86 failed pairs. The station knows
the box it packs into (the shoe type's ``default_box``), so the box is the rectangle of that outer
size that the rim pixels outline best: for each heading, the two long
walls are the two peaks of the pixels' positions across a heading that lie the box's width apart, and the
short walls the two that lie its length apart along it (1-D correlations over every heading, a
few milliseconds).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

BIN_M = 0.004
"""Histogram bin of the rim pixels' positions (a wall's rim is 4-5 mm thick, its top face ~1 cm seen)."""

WALL_BAND_M = 0.012
"""Rim pixels within this of a fitted wall count as on it."""

MIN_SUPPORT = 0.55
"""Least share of the fitted rectangle's outline that rim pixels must cover for it to be the box."""

MAX_INTERIOR = 0.5
"""Most share of the rim-height pixels that may lie well inside the fitted rectangle (3 cm in from its
walls): an open box is hollow at rim height, a closed one or a solid block is not."""


def _peaks_apart(values: NDArray[np.float64], gap: float) -> tuple[float, float]:
    """(score, lower) of the two histogram bins ``gap`` apart with the most values between them."""
    lo = float(values.min()) - gap
    edges = np.arange(lo, float(values.max()) + gap + BIN_M, BIN_M)
    hist, _ = np.histogram(values, edges)
    k = max(1, int(round(gap / BIN_M)))
    window = np.convolve(hist, np.ones(3), mode="same")  # a wall's pixels spread over a bin or two
    if len(window) <= k:
        return 0.0, lo
    score = window[:-k] + window[k:]
    i = int(np.argmax(score))
    return float(score[i]), float(edges[i] + BIN_M / 2)


def fit_known_box(rim_xy: NDArray[np.float64], length: float, width: float, wall: float,
                  step_deg: float = 1.5) -> tuple[NDArray[np.float64], float] | None:
    """The four outer rim corners (4 x 2, in order) of the box of inner ``length`` x ``width`` and ``wall``
    that the rim points (base-frame xy on the rim plane) outline best, any heading, and the share of
    its outline they cover; None when no rectangle is covered by :data:`MIN_SUPPORT` of it."""
    pts = np.asarray(rim_xy, float).reshape(-1, 2)
    if len(pts) < 50:
        return None
    length, width = length + wall, width + wall  # the walls' centre lines: where the rim's pixels peak
    best: tuple[float, float, float, float] | None = None
    for theta in np.radians(np.arange(0.0, 180.0, step_deg)):
        ex = np.array([math.cos(theta), math.sin(theta)])
        ey = np.array([-ex[1], ex[0]])
        along, across = pts @ ex, pts @ ey
        score_y, y0 = _peaks_apart(across, width)
        score_x, x0 = _peaks_apart(along, length)
        score = score_x + score_y
        if best is None or score > best[0]:
            best = (score, float(theta), x0, y0)
    assert best is not None
    _, theta, x0, y0 = best
    ex = np.array([math.cos(theta), math.sin(theta)])
    ey = np.array([-ex[1], ex[0]])
    centre_line = np.array([x0 * ex + y0 * ey, (x0 + length) * ex + y0 * ey,
                            (x0 + length) * ex + (y0 + width) * ey, x0 * ex + (y0 + width) * ey])
    support = outline_support(pts, centre_line)
    inside = (np.abs(pts @ ex - (x0 + length / 2)) < length / 2 - 0.03) & (np.abs(pts @ ey - (y0 + width / 2))
                                                                          < width / 2 - 0.03)
    if support < MIN_SUPPORT or inside.mean() > MAX_INTERIOR:
        return None
    h = wall / 2  # the outer corners, half a wall outside the centre lines
    outer = centre_line + np.array([-ex - ey, ex - ey, ex + ey, -ex + ey]) * h
    return outer, support


def outline_support(pts: NDArray[np.float64], corners: NDArray[np.float64], step: float = 0.01) -> float:
    """Share of the rectangle's outline (sampled every ``step``) with a rim point within WALL_BAND_M."""
    samples = []
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        n = max(2, int(np.linalg.norm(b - a) / step))
        samples.append(a + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (b - a))
    outline = np.concatenate(samples)
    cell = {(int(x // WALL_BAND_M), int(y // WALL_BAND_M)) for x, y in pts}
    covered = 0
    for x, y in outline:
        cx, cy = int(x // WALL_BAND_M), int(y // WALL_BAND_M)
        if any((cx + dx, cy + dy) in cell for dx in (-1, 0, 1) for dy in (-1, 0, 1)):
            covered += 1
    return covered / len(outline)


__all__ = ["MIN_SUPPORT", "fit_known_box", "outline_support"]
