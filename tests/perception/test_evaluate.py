"""Threshold calibration of eq. s1: the searched thresholds beat the per-map midpoints where maps compete."""

import numpy as np

from domain.scene import ShoeState, VisibleSide
from perception.evaluate import best_threshold


def _cases() -> tuple[list[np.ndarray], list[tuple[ShoeState, VisibleSide | None]], list[tuple[bool, ...]]]:
    # toe, heel, topline, outside, inside. Top-state side peaks are weak (0.30), a face looking up
    # peaks high (0.8), a face on the table still leaves 0.22 on its map. Most shoes with a visible
    # side point are not in the top state, so the midpoint of each side map (seen median ~0.5,
    # hidden 0.22) lies above 0.30 and every top-state shoe comes out as side; the search finds a
    # threshold between 0.22 and 0.30 that gets all of them right.
    rng = np.random.default_rng(0)
    conf, truth, vis = [], [], []
    for _ in range(10):
        conf.append(np.array([0.9, 0.9, 0.8, 0.30, 0.30]) + rng.uniform(-0.01, 0.01, 5))
        truth.append((ShoeState.TOP, None))
        vis.append((True, True, True, True, True))
    for _ in range(20):
        conf.append(np.array([0.9, 0.9, 0.8, 0.8, 0.22]) + rng.uniform(-0.01, 0.01, 5))
        truth.append((ShoeState.SIDE, VisibleSide.OUTSIDE))
        vis.append((True, True, True, True, False))
        conf.append(np.array([0.9, 0.9, 0.8, 0.22, 0.8]) + rng.uniform(-0.01, 0.01, 5))
        truth.append((ShoeState.SIDE, VisibleSide.INSIDE))
        vis.append((True, True, True, False, True))
        conf.append(np.array([0.9, 0.9, 0.1, 0.5, 0.5]) + rng.uniform(-0.01, 0.01, 5))
        truth.append((ShoeState.BOTTOM, None))
        vis.append((True, True, False, True, True))
    return conf, truth, vis


def test_searched_thresholds_get_every_state_right() -> None:
    conf, truth, vis = _cases()
    thresholds, accuracy = best_threshold(conf, truth, vis)
    assert accuracy == 1.0
    assert 0.23 < thresholds[3] < 0.29 and 0.23 < thresholds[4] < 0.29


def test_without_search_the_midpoints_miss_top_states() -> None:
    conf, truth, vis = _cases()
    _, accuracy = best_threshold(conf, truth, vis, rounds=0)
    assert accuracy < 0.9
