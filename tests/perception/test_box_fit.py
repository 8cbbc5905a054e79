"""The box found by its known size when a shoe as high as its rim leans on it."""

import math

import numpy as np
import pytest

from domain.catalogue.loader import load_box, load_shoe
from hal.messages import D415_COLOR_640x480, RgbdFrame
from hal.sim.world import CellWorld
from perception.box_fit import fit_known_box
from perception.pipeline import Perceiver
from perception.prior import ShoePrior

L, W, WALL = 0.30, 0.22, 0.004


def rim_points(centre: tuple[float, float], heading: float, rng: np.random.Generator) -> np.ndarray:
    """Points on a box's rim (walls' centre lines, 3 mm of scatter), heading ``heading``."""
    ex, ey = np.array([math.cos(heading), math.sin(heading)]), np.array([-math.sin(heading), math.cos(heading)])
    a, b = (L + WALL) / 2, (W + WALL) / 2
    t = rng.uniform(-1, 1, 400)
    sides = [np.outer(t * a, ex) + b * ey, np.outer(t * a, ex) - b * ey,
             np.outer(t * b, ey) + a * ex, np.outer(t * b, ey) - a * ex]
    return np.concatenate(sides) + np.asarray(centre) + rng.normal(0, 0.003, (1600, 2))


@pytest.mark.parametrize("heading", [0.0, 0.4, -1.1])
def test_the_rectangle_of_the_known_size_is_found_through_a_shoe_at_rim_height(heading: float) -> None:
    rng = np.random.default_rng(1)
    rim = rim_points((0.55, 0.27), heading, rng)
    shoe = rng.uniform([0.30, 0.02], [0.42, 0.16], (1500, 2))  # a shoe's top beside one corner, as many points
    fitted = fit_known_box(np.concatenate([rim, shoe]), L, W, WALL)
    assert fitted is not None
    corners, support = fitted
    assert np.allclose(corners.mean(axis=0), [0.55, 0.27], atol=0.006) and support > 0.9
    sides = sorted(float(np.linalg.norm(corners[(i + 1) % 4] - corners[i])) for i in range(4))
    assert np.allclose(sides, [W + 2 * WALL] * 2 + [L + 2 * WALL] * 2, atol=0.01)  # the outer rim


def test_no_box_of_that_size_is_no_fit() -> None:
    rng = np.random.default_rng(2)
    lid_on = rng.uniform([0.40, 0.16], [0.70, 0.38], (3000, 2))  # a closed box: solid at rim height
    assert fit_known_box(lid_on, L, W, WALL) is None
    small = rim_points((0.55, 0.27), 0.0, rng) * 0.5  # a box half the size
    assert fit_known_box(small, L, W, WALL) is None
    assert fit_known_box(rim_points((0.5, 0.2), 0.0, rng)[:30], L, W, WALL) is None  # too few points


def test_the_pipeline_finds_the_box_a_shoe_leans_on_once_it_knows_the_box() -> None:
    sports = load_shoe("sports")
    world = CellWorld(sports, load_box("sports"), seed=9217)
    world.reset("side+side-io", 9217)  # a shoe on its side with its heel on the box's wall, as high as the rim
    color, depth = world.render()
    frame = RgbdFrame(color, depth, D415_COLOR_640x480)
    perceiver = Perceiver()
    assert "box not found" in perceiver.perceive(frame).problems  # alone, the outline through the shoe is no box
    perceiver.expect_pair(ShoePrior.from_model(sports))
    result = perceiver.perceive(frame)
    assert result.box is not None and result.ok, result.problems
    truth = world.snapshot().box
    assert np.allclose(result.box.center[:2], truth.center[:2], atol=0.01)
    assert np.allclose(result.box.size[:2], truth.size[:2], atol=0.01)
    assert any("known size" in note for note in result.notes) and len(result.shoes) == 2
