"""The paper's single experiments in the section physics, and one definition shared with the planners.

The experiments' section-plane paths are built from domain.toppling and domain.motions (through
skills.params); the planned ones come from the real planners. These tests pin that both are the
same motion, so the calibration measures what a packing run commands.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cell.bench import experiments as ex
from domain import motions
from domain.catalogue import load_box, load_shoe
from domain.scene import ShoeState
from domain.toppling import gripper_arc, side_toppling_angle, top_toppling_angle
from hal.robot import DEFAULT_TCP_OFFSET
from hal.sim import section as sec
from skills import params as skill_params

NAMES = ("sports", "high_heel", "leather", "sandal")


@pytest.mark.parametrize("direction", (1, -1))
def test_push_topples_bottom_to_the_predicted_side(direction: int) -> None:
    """Pushing towards +y rolls the sole-up shoe clockwise: shoe +Y ends up (and -Y for a -y push)."""
    shoe = load_shoe("sports")
    result = ex.topple(shoe, ShoeState.BOTTOM, sec.nominal_params(shoe), direction=direction)
    assert result.state is ShoeState.SIDE
    assert result.plus_y_up is (direction > 0)
    assert np.sign(result.pose.y) == direction  # it moved the way it was pushed


def test_no_push_no_topple() -> None:
    shoe = load_shoe("sports")
    pose = sec.rest_pose(shoe, ShoeState.BOTTOM)
    far = ex.nominal_push_path(shoe, sec.SectionPose(pose.y + 0.5, pose.z, pose.roll), 1)
    result = sec.run_motions(shoe, pose, sec.nominal_params(shoe), far)
    assert result.state is ShoeState.BOTTOM and abs(result.pose.y - pose.y) < 1e-3


@pytest.mark.parametrize("name", NAMES)
def test_release_beyond_edge_falls_in_before_edge_stays(name: str) -> None:
    shoe = load_shoe(name)
    box = sec.BoxSection.of(load_box(name))
    params = sec.nominal_params(shoe)
    inside = ex.drop(shoe, box, 0.015, params)
    assert inside.placement == "in_box" and inside.state is not ShoeState.TOP
    # Centre of mass over the wall top (2 mm outside its inner face): the shoe stays on the rim.
    on_rim = ex.drop(shoe, box, -0.002, params)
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
            alone = ex.drop(shoe, box, offset, params)
            if alone.state is ShoeState.BOTTOM or (alone.state is ShoeState.SIDE and alone.z_axis[0] < 0):
                over_rolled += 1
                second = ex.drop(shoe, box, offset, params, second=True)
                assert ex.drop_succeeded(second), (seed, offset, second.label)
    assert over_rolled >= 2


def test_same_seed_same_result() -> None:
    shoe = load_shoe("sandal")
    box = load_box("sandal")

    def run(seed: int) -> tuple[float, float, float, str]:
        rng = np.random.default_rng(seed)
        r = ex.drop(shoe, sec.BoxSection.of(box), 0.01, sec.sample_params(shoe, rng, box))
        t = ex.topple(shoe, ShoeState.TOP, sec.sample_params(shoe, rng))
        return r.pose.y, r.pose.roll, t.pose.roll, t.label

    assert run(3) == run(3)
    assert {run(s) for s in range(6)} != {run(3)}  # the seed does change the physics




def test_the_planners_parameters_are_the_domains_motions() -> None:
    """One definition: skills.params extends domain.motions, it does not copy it."""
    assert issubclass(skill_params.ToppleParams, motions.ToppleMotion)
    assert issubclass(skill_params.PushParams, motions.PushMotion)
    assert skill_params.SIDE_DEFAULTS is motions.SIDE_DEFAULTS
    assert skill_params.SLENDER_SIDE_DEFAULTS is motions.SLENDER_SIDE_DEFAULTS
    assert skill_params.side_defaults is motions.side_defaults
    assert skill_params.ContactPlaceParams().rim_gap == motions.RIM_GAP
    assert skill_params.PickPlaceParams().release_gap == motions.RELEASE_GAP
    from skills.topple import side_defaults

    assert side_defaults is motions.side_defaults


@pytest.mark.parametrize(("state", "motion"), [(ShoeState.SIDE, skill_params.SIDE_TOPPLE),
                                               (ShoeState.TOP, skill_params.TOP_TOPPLE)])
def test_the_rotation_path_is_domain_toppling_s_arc(state: ShoeState, motion: skill_params.ToppleParams) -> None:
    """Every fingertip sample of the arc motion lies on domain.toppling.gripper_arc for theta (1 + overshoot)."""
    shoe = load_shoe("sandal")
    pose = sec.resting_pose(shoe, state)
    hull = pose.transform(np.array(shoe.outline))
    across, up = float(np.ptp(hull[:, 0])), float(np.ptp(hull[:, 1]))
    inset, press, overshoot = motion.calibration()
    if state is ShoeState.SIDE:
        edge, contact = pose.y, np.array([-inset, up - press])
        theta = side_toppling_angle(shoe.width, shoe.height)
    else:
        edge = float(pose.transform(np.array([[0.0, 0.0]]))[0, 0]) + across / 2
        contact = np.array([-across / 2 - inset, up - press])
        theta = top_toppling_angle(shoe.width, shoe.height)
    arc = gripper_arc(contact, theta * (1 + overshoot), DEFAULT_TCP_OFFSET)
    path = ex.nominal_rotation_path(shoe, pose, 1, motion)[1]
    radius = np.hypot(path.y - edge - arc.center[0], path.z - arc.center[1])
    assert radius == pytest.approx(np.full(len(radius), DEFAULT_TCP_OFFSET), abs=1e-9)
    assert (path.y[0] - edge, path.z[0]) == pytest.approx(tuple(arc.contact), abs=1e-9)
    assert (path.y[-1] - edge, path.z[-1]) == pytest.approx(tuple(arc.contact_end), abs=1e-9)
    # The tool axis points from the flange (arc centre) to the tip: phi is its tilt from straight down.
    tilt = np.arctan2(path.y - edge - arc.center[0], -(path.z - arc.center[1]))
    assert path.phi == pytest.approx(tilt, abs=1e-9)


def _contact_motion(planned: ex.PlannedExperiment) -> sec.FingerPath:
    return planned.paths[max(i for i, m in enumerate(planned.plan.motions) if m.contact)]


def _distance_to(path: sec.FingerPath, other: sec.FingerPath, shift: float) -> float:
    """Largest distance (m) from a sample of ``path`` (moved by ``shift`` in y) to the polyline of ``other``."""
    t = np.linspace(0.0, other.duration, 2000)
    oy, oz, _ = other.at(t)
    d = np.hypot((path.y - shift)[:, None] - oy[None], path.z[:, None] - oz[None])
    return float(d.min(axis=1).max())


@pytest.mark.parametrize(("name", "state"), [("sandal", ShoeState.SIDE), ("sandal", ShoeState.TOP),
                                             ("sandal", ShoeState.BOTTOM), ("high_heel", ShoeState.SIDE),
                                             ("sports", ShoeState.TOP), ("leather", ShoeState.TOP)])
def test_a_planned_topple_projected_into_the_section_is_the_experiments_finger_path(
        name: str, state: ShoeState) -> None:
    """The planner's TCP path (IK, ruckig, forward kinematics, CellWorld's projection) and the
    section-plane path agree within a millimetre at the contact, over the whole push or arc, for a
    shoe that lies at its nominal roll."""
    shoe = load_shoe(name)
    planned = ex.planned_topple(shoe, state)
    pose = sec.resting_pose(shoe, state)
    nominal = (ex.nominal_push_path(shoe, pose, 1) if state is ShoeState.BOTTOM else
               ex.nominal_rotation_path(shoe, pose, 1, skill_params.SIDE_TOPPLE if state is ShoeState.SIDE
                                        else skill_params.TOP_TOPPLE))[1]
    ours = _contact_motion(planned)
    shift = planned.start.y - pose.y
    assert _distance_to(ours, nominal, shift) < 1e-3
    assert ours.phi[0] == pytest.approx(nominal.phi[0], abs=math.radians(0.5))
    assert ours.phi[-1] == pytest.approx(nominal.phi[-1], abs=math.radians(0.5))


def test_the_planned_experiment_follows_the_planner_when_the_calibration_changes() -> None:
    """A deeper press in the ToppleParams moves the planned contact down by as much: one parameter, both paths."""
    shoe = load_shoe("sandal")
    base = _contact_motion(ex.planned_topple(shoe, ShoeState.SIDE))
    deeper = skill_params.ToppleParams(side_rotation=motions.SideRotation.PAPER, press_depth=0.015,
                                       contact_inset=0.025, overshoot=0.3)
    moved = _contact_motion(ex.planned_topple(shoe, ShoeState.SIDE, side=deeper))
    assert base.z[0] - moved.z[0] == pytest.approx(0.010, abs=1e-3)


def test_a_planned_toppling_trial_repeats_and_topples() -> None:
    shoe = load_shoe("sandal")
    params = sec.nominal_params(shoe)
    first = ex.planned_topple_episode(shoe, ShoeState.TOP, params, offset=0.002)
    assert first.state is ShoeState.SIDE
    again = ex.planned_topple_episode(shoe, ShoeState.TOP, params, offset=0.002)
    assert (again.pose, again.label) == (first.pose, first.label)
