"""The toppling equations (Algorithm 1, eqs. 9-12s) against values worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domain.toppling import (
    ToppleGeometryError,
    eq9_alpha1,
    eq10_beta1,
    eq10s_beta1_max,
    eq11_alpha2,
    eq12_beta2,
    eq12s_beta2_max,
    gripper_arc,
    side_angles,
    side_toppling_angle,
    top_angles,
    top_toppling_angle,
)


def test_side_state_by_hand() -> None:
    # W = 0.10 m (vertical now), H = 0.12 m (across now), L = 0.20 m.
    # theta1 = atan(0.12 / 0.10) = atan(1.2) = 50.194 deg
    # eq 9:  sin(alpha1/2) = 0.10 / 0.20 * sin(25.097 deg) = 0.5 * 0.42415 = 0.212076 -> alpha1 = 24.488 deg
    # eq 10: beta1 = 24.488/2 + 50.194/2 = 37.341 deg
    # eq 10s: cos(beta1max) = 1 - 0.10/0.20 = 0.5 -> beta1max = 60 deg
    theta = side_toppling_angle(0.10, 0.12)
    assert math.degrees(theta) == pytest.approx(50.194, abs=1e-3)
    alpha = eq9_alpha1(0.10, theta, 0.20)
    assert math.degrees(alpha) == pytest.approx(24.488, abs=1e-3)
    assert math.degrees(eq10_beta1(alpha, theta)) == pytest.approx(37.341, abs=1e-3)
    assert math.degrees(eq10s_beta1_max(0.10, 0.20)) == pytest.approx(60.0, abs=1e-9)
    a = side_angles(0.10, 0.12, 0.20)
    assert a.feasible and a.alpha == pytest.approx(alpha)


def test_top_state_by_hand() -> None:
    # W = 0.10 m (across), H = 0.12 m (vertical), L = 0.20 m.
    # theta2 = atan(0.10 / 0.12) = 39.806 deg
    # eq 11: r = sqrt(0.05^2 + 0.12^2) = 0.13; sin(alpha2/2) = 0.13/0.20 * sin(19.903 deg) = 0.65 * 0.340408
    #        = 0.221265 -> alpha2/2 = 12.784 deg, alpha2 = 25.568 deg
    # eq 12: beta2 = 12.784 + 19.903 - atan(0.05/0.12) (= 22.620) = 10.067 deg
    # eq 12s: cos(beta2max) = 1 - 0.12/0.20 = 0.4 -> beta2max = 66.422 deg
    theta = top_toppling_angle(0.10, 0.12)
    assert math.degrees(theta) == pytest.approx(39.806, abs=1e-3)
    alpha = eq11_alpha2(0.10, 0.12, theta, 0.20)
    assert math.degrees(alpha) == pytest.approx(25.568, abs=1e-3)
    assert math.degrees(eq12_beta2(alpha, theta, 0.10, 0.12)) == pytest.approx(10.067, abs=1e-3)
    assert math.degrees(eq12s_beta2_max(0.12, 0.20)) == pytest.approx(66.422, abs=1e-3)
    assert top_angles(0.10, 0.12, 0.20).feasible


def test_infeasible_when_the_shoe_is_flat_and_wide() -> None:
    # Side state W = 0.02 (vertical), H = 0.12 (across), L = 0.20:
    # theta1 = atan(6) = 80.538 deg; sin(alpha1/2) = 0.1 * sin(40.269 deg) = 0.064628 -> alpha1 = 7.411 deg
    # beta1 = 3.705 + 40.269 = 43.974 deg; cos(beta1max) = 1 - 0.02/0.2 = 0.9 -> beta1max = 25.842 < beta1.
    a = side_angles(0.02, 0.12, 0.20)
    assert math.degrees(a.beta) == pytest.approx(43.974, abs=1e-3)
    assert math.degrees(a.beta_max) == pytest.approx(25.842, abs=1e-3)
    assert not a.feasible


def test_meaningless_sizes_are_refused() -> None:
    with pytest.raises(ToppleGeometryError, match="too short"):
        eq9_alpha1(0.5, math.radians(80), 0.2)  # 0.5 sin 40 deg = 0.321 > L = 0.2
    with pytest.raises(ToppleGeometryError, match="positive"):
        side_angles(0.0, 0.1, 0.2)
    with pytest.raises(ToppleGeometryError, match="positive"):
        top_angles(0.1, float("nan"), 0.2)


@pytest.mark.parametrize(("w", "h"), [(0.10, 0.12), (0.08, 0.13), (0.094, 0.08)])
def test_arc_construction_reproduces_eqs_10_and_12(w: float, h: float) -> None:
    """The chord construction of the planner gives the paper's tilt beta and rotation alpha."""
    side = side_angles(w, h, 0.2)
    arc = gripper_arc(np.array([0.0, w]), side.theta, 0.2)
    assert arc.tilt_start == pytest.approx(side.beta, abs=1e-9)
    assert arc.phi_end - arc.phi_start == pytest.approx(side.alpha, abs=1e-9)
    top = top_angles(w, h, 0.2)
    arc = gripper_arc(np.array([-w / 2, h]), top.theta, 0.2)
    assert arc.tilt_start == pytest.approx(top.beta, abs=1e-9)
    assert arc.phi_end - arc.phi_start == pytest.approx(top.alpha, abs=1e-9)
    # Both ends of the fingertip arc lie on the shoe's contact-point circle about the edge.
    assert np.linalg.norm(arc.fingertip(arc.phi_end)) == pytest.approx(math.hypot(w / 2, h), abs=1e-9)
    assert np.allclose(arc.fingertip(arc.phi_end), arc.contact_end)
    # eq 12s: with beta <= beta_max the whole fingertip circle stays above the table.
    assert arc.lowest_height() >= -1e-9


def test_the_side_rotation_is_chosen_by_the_section_s_aspect() -> None:
    """domain.motions.side_defaults: slender from across / up >= SLENDER_ASPECT under ``auto``; a named choice wins."""
    from domain.motions import (
        SIDE_DEFAULTS,
        SLENDER_ASPECT,
        SLENDER_SIDE_DEFAULTS,
        SideRotation,
        side_defaults,
    )

    assert side_defaults(SLENDER_ASPECT * 0.07, 0.07) is SLENDER_SIDE_DEFAULTS
    assert side_defaults(SLENDER_ASPECT * 0.07 - 1e-4, 0.07) is SIDE_DEFAULTS
    assert side_defaults(0.2, 0.07, SideRotation.PAPER) is SIDE_DEFAULTS
    assert side_defaults(0.05, 0.07, SideRotation.SLENDER) is SLENDER_SIDE_DEFAULTS


def test_a_rotation_s_calibration_is_checked_once_set() -> None:
    from domain.motions import SIDE_DEFAULTS, ToppleMotion

    assert ToppleMotion().with_defaults(SIDE_DEFAULTS).calibration() == (0.025, 0.005, 0.3)
    with pytest.raises(ValueError, match="finite"):
        ToppleMotion().calibration()
    with pytest.raises(ValueError, match="out of range"):
        ToppleMotion(overshoot=5.0).with_defaults(SIDE_DEFAULTS).calibration()
    with pytest.raises(ValueError, match="side_rotation"):
        ToppleMotion(side_rotation="sideways")  # type: ignore[arg-type]
