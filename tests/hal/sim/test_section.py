"""Section physics: rest states, pushes, box-edge drops, the first shoe as a stop, determinism."""

import numpy as np
import pytest

from domain.catalogue import load_box, load_shoe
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


@pytest.mark.parametrize("direction", (1, -1))
def test_push_topples_bottom_to_the_predicted_side(direction: int) -> None:
    """Pushing towards +y rolls the sole-up shoe clockwise: shoe +Y ends up (and -Y for a -y push)."""
    shoe = load_shoe("sports")
    result = sec.topple(shoe, ShoeState.BOTTOM, sec.nominal_params(shoe), direction=direction)
    assert result.state is ShoeState.SIDE
    assert result.plus_y_up is (direction > 0)
    assert np.sign(result.pose.y) == direction  # it moved the way it was pushed


def test_no_push_no_topple() -> None:
    shoe = load_shoe("sports")
    pose = sec.rest_pose(shoe, ShoeState.BOTTOM)
    far = sec.nominal_push_path(shoe, sec.SectionPose(pose.y + 0.5, pose.z, pose.roll), 1)
    result = sec.run_motions(shoe, pose, sec.nominal_params(shoe), far)
    assert result.state is ShoeState.BOTTOM and abs(result.pose.y - pose.y) < 1e-3


@pytest.mark.parametrize("name", NAMES)
def test_release_beyond_edge_falls_in_before_edge_stays(name: str) -> None:
    shoe = load_shoe(name)
    box = sec.BoxSection.of(load_box(name))
    params = sec.nominal_params(shoe)
    inside = sec.drop(shoe, box, 0.015, params)
    assert inside.placement == "in_box" and inside.state is not ShoeState.TOP
    # Centre of mass over the wall top (2 mm outside its inner face): the shoe stays on the rim.
    on_rim = sec.drop(shoe, box, -0.002, params)
    assert on_rim.placement == "on_edge" and on_rim.state is ShoeState.TOP


def test_first_shoe_in_box_blocks_over_rolling() -> None:
    """Sandal trials that over-roll past the side state alone stop on their side against a packed first shoe."""
    shoe = load_shoe("sandal")
    box_model = load_box("sandal")
    box = sec.BoxSection.of(box_model)
    over_rolled = 0
    for seed in range(40):
        params = sec.sample_params(shoe, np.random.default_rng(seed), box_model)
        for offset in (0.005, 0.02, 0.025):
            alone = sec.drop(shoe, box, offset, params)
            if alone.state is ShoeState.BOTTOM or (alone.state is ShoeState.SIDE and alone.z_axis[0] < 0):
                over_rolled += 1
                second = sec.drop(shoe, box, offset, params, second=True)
                assert sec.drop_succeeded(second), (seed, offset, second.label)
    assert over_rolled >= 2


def test_same_seed_same_result() -> None:
    shoe = load_shoe("sandal")
    box = load_box("sandal")

    def run(seed: int) -> tuple[float, float, float, str]:
        rng = np.random.default_rng(seed)
        r = sec.drop(shoe, sec.BoxSection.of(box), 0.01, sec.sample_params(shoe, rng, box))
        t = sec.topple(shoe, ShoeState.TOP, sec.sample_params(shoe, rng))
        return r.pose.y, r.pose.roll, t.pose.roll, t.label

    assert run(3) == run(3)
    assert {run(s) for s in range(6)} != {run(3)}  # the seed does change the physics


def test_kinematic_angles_follow_eqs_9_to_12() -> None:
    shoe = load_shoe("sports")
    w, h = shoe.width, shoe.height
    theta, alpha, beta, beta_max = sec.rotation_angles(shoe, ShoeState.SIDE, 0.16)
    assert theta == pytest.approx(np.arctan(h / w))
    assert w * np.sin(theta / 2) == pytest.approx(0.16 * np.sin(alpha / 2))
    assert beta == pytest.approx(alpha / 2 + theta / 2)
    assert 0.16 * np.cos(beta_max) + w == pytest.approx(0.16)
    theta2, alpha2, beta2, _ = sec.rotation_angles(shoe, ShoeState.TOP, 0.16)
    assert np.hypot(w / 2, h) * np.sin(theta2 / 2) == pytest.approx(0.16 * np.sin(alpha2 / 2))
    assert beta2 == pytest.approx(alpha2 / 2 + theta2 / 2 - np.arctan(w / 2 / h))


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
