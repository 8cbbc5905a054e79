"""ruckig joint moves and Cartesian lines stay within the UR5e limits (sampled at 1 ms)."""

from __future__ import annotations

import numpy as np
import pytest

from hal.robot import HOME_Q, UR5E_LIMITS, default_robot
from skills.cartesian import PathError, plan_linear_move
from skills.ik import IkSolver, UnreachableError
from skills.kinematics import tcp_poses, tool_down_pose
from skills.trajectory import SAMPLE_PERIOD, joint_profile, plan_joint_move, sample_profile, scaled_limits

TOL = 1e-6


def _random_pairs(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(7)
    home = np.array(HOME_Q)
    return [(home + rng.uniform(-1.5, 1.5, 6), home + rng.uniform(-1.5, 1.5, 6)) for _ in range(n)]


@pytest.mark.parametrize("speed_scale", [0.25, 0.5, 1.0])
def test_joint_moves_respect_limits_at_1ms(speed_scale: float) -> None:
    v, a, j = scaled_limits(UR5E_LIMITS, speed_scale)
    for q0, q1 in _random_pairs(6):
        prof = joint_profile(q0, q1, speed_scale=speed_scale)
        t = np.arange(0.0, prof.duration, 0.001)
        _q, qd, qdd = sample_profile(prof, t)
        assert np.all(np.abs(qd) <= v + TOL)
        assert np.all(np.abs(qdd) <= a + TOL)
        jerk = np.diff(qdd, axis=0) / 0.001
        # Finite differences of a piecewise-constant jerk straddle its switches; bound them generously.
        assert np.all(np.abs(jerk) <= j * 1.01 + 1e-6)
        assert np.allclose(prof.at_time(prof.duration)[0], q1, atol=1e-9)


def test_sampled_trajectory_is_what_the_arm_gets() -> None:
    for q0, q1 in _random_pairs(4):
        traj = plan_joint_move(q0, q1)
        t, q = traj.times(), traj.positions()
        assert t[0] == 0.0 and np.all(np.diff(t) <= SAMPLE_PERIOD + 1e-9)
        assert np.allclose(q[0], q0) and np.allclose(q[-1], q1)
        v = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
        assert np.all(v <= np.asarray(UR5E_LIMITS.velocity) * 0.5 + 1e-6)
        assert traj.points[-1].qd == (0.0,) * 6


def test_time_optimal_against_the_single_joint_closed_form() -> None:
    # One joint moving 2 rad at full limits (v 3.1416, a 8, j 60): the acceleration phase lasts
    # v/a + a/j = 0.3927 + 0.1333 = 0.5260 s and covers v * 0.5260 / 2 = 0.8262 rad; twice that is 1.6524 rad,
    # so 0.3476 rad cruise at v = 0.1106 s: total 2 * 0.5260 + 0.1106 = 1.1627 s.
    q0 = np.array(HOME_Q)
    q1 = q0.copy()
    q1[0] += 2.0
    assert joint_profile(q0, q1, speed_scale=1.0).duration == pytest.approx(1.1627, abs=2e-4)


def test_zero_length_move_is_one_point() -> None:
    home = np.array(HOME_Q)
    assert len(plan_joint_move(home, home).points) == 1


def test_bad_speed_scale_and_positions_are_refused() -> None:
    home = np.array(HOME_Q)
    with pytest.raises(ValueError, match="speed_scale"):
        plan_joint_move(home, home, speed_scale=1.5)
    far = home.copy()
    far[2] = 4.0
    with pytest.raises(ValueError, match="outside the joint position limits"):
        plan_joint_move(home, far)


def test_linear_move_is_straight_continuous_and_within_limits() -> None:
    robot = default_robot()
    ik = IkSolver(robot)
    start = tool_down_pose(np.array([0.6, -0.2, 0.20]), 0.4)
    q0 = ik.solve(start, np.array(HOME_Q))
    goal = tool_down_pose(np.array([0.55, -0.1, 0.05]), 0.9)
    traj = plan_linear_move(robot, q0, goal, ik=ik)
    q, t = traj.positions(), traj.times()
    p = tcp_poses(q, robot.tcp_offset)[:, :3, 3]
    a, b = start[:3, 3], goal[:3, 3]
    u = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    off_line = np.linalg.norm(p - (a + u[:, None] * (b - a)), axis=1)
    assert off_line.max() < 0.003
    assert np.allclose(tcp_poses(q[-1], robot.tcp_offset)[0], goal, atol=1e-4)
    v = np.diff(q, axis=0) / np.diff(t)[:, None]
    acc = np.diff(v, axis=0) / np.diff(t)[1:, None]
    assert np.all(np.abs(v) <= np.asarray(UR5E_LIMITS.velocity) + 1e-6)
    assert np.all(np.abs(acc) <= np.asarray(UR5E_LIMITS.acceleration) * 1.05)
    assert np.all(np.diff(t) <= SAMPLE_PERIOD + 1e-9)


def test_linear_move_through_the_base_is_refused() -> None:
    robot = default_robot()
    ik = IkSolver(robot)
    q0 = np.array(HOME_Q)
    start = robot.tcp_pose(q0)
    goal = start.copy()
    goal[:3, 3] = [-0.49, -0.13, 0.29]  # straight through the robot's own axis
    with pytest.raises((PathError, UnreachableError)):
        plan_linear_move(robot, q0, goal, ik=ik)
