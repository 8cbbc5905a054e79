"""The catalogue's prior in perception: allowed states, a missing toe or heel, W and H far from the section."""

from dataclasses import replace

import numpy as np
import pytest

from domain.catalogue.loader import load_shoe
from domain.scene import ShoeState
from hal.messages import RgbdFrame
from perception.geometry import HEEL, TOE, TOPLINE
from perception.pipeline import KeypointModel, Perceiver
from perception.prior import SIZE_TOLERANCE_M, ShoePrior, allowed_state, complete_ends, size_or_section
from tests.perception.test_pipeline import PAIR, _frame

SPORTS = ShoePrior.from_model(load_shoe("sports"))
HIGH_HEEL = ShoePrior.from_model(load_shoe("high_heel"))


def test_the_prior_is_the_catalogue_section() -> None:
    model = load_shoe("high_heel")
    assert HIGH_HEEL.stable_states == {ShoeState.TOP, ShoeState.SIDE}
    assert HIGH_HEEL.section(ShoeState.TOP) == (model.size.width, model.size.height)
    assert HIGH_HEEL.section(ShoeState.SIDE) == (model.size.height, model.size.width)  # lying, its height is across


def test_a_type_without_a_bottom_state_is_not_read_bottom_up() -> None:
    apart = np.array([[100, 50], [0, 50], [20, 50], [50, 80], [50, 20]], float)  # side keypoints on both flanks
    topline_weak = np.array([0.9, 0.9, 0.2, 0.8, 0.8])
    assert allowed_state(topline_weak, 0.5, apart, SPORTS)[0] is ShoeState.BOTTOM  # sports can lie sole up
    state, _, visible, note = allowed_state(topline_weak, 0.5, apart, HIGH_HEEL)
    assert state is ShoeState.TOP and visible[TOPLINE] and note is not None and "cannot rest" in note


def _blob(length_px: int = 120) -> np.ndarray:
    mask = np.zeros((200, 300), bool)
    mask[80:120, 90:90 + length_px] = True  # a shoe along x, heel end at x = 90
    return mask


def test_a_missing_heel_is_put_the_types_length_from_the_toe() -> None:
    kp = np.array([[205, 100], [40, 20], [120, 100], [150, 90], [150, 110]], float)  # heel peak far off
    completed = complete_ends(kp, (True, False, True, True, True), _blob(), 110.0)
    assert completed is not None
    points, note = completed
    assert np.allclose(points[HEEL], [95, 100], atol=2.0) and "heel not found" in note
    assert np.array_equal(points[TOE], kp[TOE])


def test_a_weak_peak_where_the_length_puts_it_is_kept() -> None:
    kp = np.array([[205, 100], [100, 104], [120, 100], [150, 90], [150, 110]], float)
    points, note = complete_ends(kp, (True, False, True, True, True), _blob(), 110.0) or (None, "")
    assert points is not None and np.array_equal(points[HEEL], kp[HEEL]) and "weak peak" in note


def test_both_ends_missing_or_found_is_left_to_the_caller() -> None:
    kp = np.zeros((5, 2))
    assert complete_ends(kp, (False, False, True, True, True), _blob(), 110.0) is None
    assert complete_ends(kp, (True, True, True, True, True), _blob(), 110.0) is None


@pytest.mark.parametrize("state", [ShoeState.TOP, ShoeState.SIDE])
def test_a_size_far_from_the_section_falls_back_to_it_and_says_so(state: ShoeState) -> None:
    w0, h0 = SPORTS.section(state)
    assert size_or_section(w0 + 0.01, h0 - 0.01, state, SPORTS) == (w0 + 0.01, h0 - 0.01, None)
    width, height, note = size_or_section(w0, h0 + SIZE_TOLERANCE_M + 0.01, state, SPORTS)
    assert (width, height) == (w0, h0) and note is not None and "H" in note
    width, height, note = size_or_section(float("nan"), h0, state, SPORTS)
    assert (width, height) == (w0, h0) and note is not None


class _WeakHeel:
    """The shipped network, with the heel map's peak pressed below any threshold."""

    def __init__(self, model: KeypointModel) -> None:
        self.model, self.size, self.threshold = model, model.size, model.threshold

    def __call__(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kp, conf = self.model(crops)
        conf[:, HEEL] = 0.01
        return kp, conf


@pytest.fixture(scope="module")
def pair_frame() -> RgbdFrame:
    return _frame(*PAIR)


def test_the_pipeline_completes_a_shoe_with_the_prior_and_refuses_it_without(pair_frame: RgbdFrame) -> None:
    weak = Perceiver(model=_WeakHeel(KeypointModel()))  # type: ignore[arg-type]
    alone = weak.perceive(pair_frame)
    assert not alone.shoes and sum("toe or heel not found" in p for p in alone.problems) == 2
    weak.expect_pair(SPORTS)
    known = weak.perceive(pair_frame)
    assert known.ok, known.problems
    assert len(known.shoes) == 2 and sum("heel" in n for n in known.notes) == 2
    for shoe in known.shoes:
        assert abs(shoe.length - SPORTS.length) < 0.03
        truth = min(PAIR, key=lambda t: np.linalg.norm(np.array(t.pose.position[:2]) - shoe.position[:2]))
        assert np.linalg.norm(np.array(truth.pose.position[:2]) - shoe.position[:2]) < 0.05


def test_the_pipeline_uses_the_section_only_for_a_reading_far_from_it(pair_frame: RgbdFrame) -> None:
    drawn = PAIR[0].size  # the test frame draws its shoes at this size (the simulated world at the section's)
    as_drawn = replace(SPORTS, width=drawn.width, height=drawn.height)
    perceiver = Perceiver()
    perceiver.expect_pair(as_drawn)
    right = perceiver.perceive(pair_frame)
    assert right.ok and not any("section" in n for n in right.notes)
    # told the shoes are 5 cm taller and wider than they are, every reading is beyond the tolerance:
    # the catalogue's section is used, as each shoe lies, and the notes say so
    big = replace(as_drawn, height=as_drawn.height + 0.05, width=as_drawn.width + 0.05)
    perceiver.expect_pair(big)
    wrong = perceiver.perceive(pair_frame)
    assert sum("section" in n for n in wrong.notes) == 2
    assert sorted((s.width, s.height) for s in wrong.shoes) == sorted(big.section(s.state) for s in wrong.shoes)
    perceiver.expect_pair(None)
    assert perceiver.perceive(pair_frame).notes == ()
