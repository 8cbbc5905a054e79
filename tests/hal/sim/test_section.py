"""Section physics alone: rest states, the quasi-static rest rule, settling (experiments: tests/cell/bench)."""

import numpy as np
import pytest

from domain.catalogue import load_shoe
from domain.scene import ShoeState
from hal.sim import section as sec

NAMES = ("sports", "high_heel", "leather", "sandal")


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("state", list(ShoeState))
def test_rest_states_match_the_catalogue(name: str, state: ShoeState) -> None:
    """A slightly tilted shoe stays in a state the file declares stable and leaves one it does not."""
    shoe = load_shoe(name)
    params = sec.nominal_params(shoe)
    for tilt in (-0.03, 0.03):
        pose = sec.rest_pose(shoe, state)
        result = sec.settle(shoe, sec.SectionPose(pose.y, pose.z + 0.001, pose.roll + tilt), params)
        assert result.settled
        assert (result.state is state) == shoe.has_state(str(state)), (name, state, tilt, result.label)


@pytest.mark.parametrize("name", NAMES)
def test_every_quasi_static_rest_is_a_declared_state(name: str) -> None:
    """Rolling on its outline, a shoe can only come to rest in a state its file declares stable (no
    hidden tilted rest between top and side), and each declared state is a rest."""
    shoe = load_shoe(name)
    for state in ShoeState:
        for plus_y_up in (True, False):
            rest = sec.resting_pose(shoe, state, plus_y_up)
            reached, _ = sec.classify_roll(rest.roll)
            assert shoe.has_state(str(reached)), (name, state, np.degrees(rest.roll))
            if shoe.has_state(str(state)):
                assert reached is state, (name, state, np.degrees(rest.roll))


def test_resting_pose_rolls_off_an_unstable_state_and_lies_on_the_floor() -> None:
    heel = load_shoe("high_heel")
    rest = sec.resting_pose(heel, ShoeState.BOTTOM)
    assert sec.classify_roll(rest.roll)[0] is ShoeState.SIDE
    lowest = rest.transform(np.array(heel.outline))[:, 1].min() - heel.corner_radius
    assert lowest == pytest.approx(0.0, abs=1e-9)
    upside_down = sec.rest_pose(heel, ShoeState.BOTTOM)
    settled = sec.settle(heel, sec.SectionPose(upside_down.y, upside_down.z, upside_down.roll + 0.01),
                         sec.nominal_params(heel))
    assert settled.state is ShoeState.SIDE
