"""Task-space motions: straight-line approach/retreat and general TCP pose paths (IK along the path).

The path is cut into nodes no more than ``step_m`` / ``step_rad`` apart, each solved by IK warm
started from the previous node. A jump between neighbouring nodes larger than ``max_node_jump``
(a branch switch or a singularity) refuses the path; so does a timed result whose TCP strays from
the intended path by more than ``deviation_tol``. The nodes are then timed by
:func:`skills.trajectory.time_path`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from hal.messages import JointTrajectory
from hal.robot import RobotDescription
from skills.ik import IkSolver, UnreachableError
from skills.kinematics import tcp_poses
from skills.trajectory import DEFAULT_SPEED_SCALE, SAMPLE_PERIOD, Segment, time_path

DEFAULT_STEP_M = 0.05
DEFAULT_STEP_RAD = 0.2
DEFAULT_TCP_SPEED = 0.5
"""Cartesian speed cap (m/s) of straight approach/retreat motions at speed scale 1."""
CONTACT_TCP_SPEED = 0.2
"""Cartesian speed cap (m/s) of motions that push or turn a shoe, at speed scale 1."""


class PathError(Exception):
    """A Cartesian path has no continuous joint solution or the timed path strays from it."""


def interpolate_poses(
    start: NDArray[np.float64], end: NDArray[np.float64], n: int
) -> list[NDArray[np.float64]]:
    """``n`` >= 2 poses from start to end: position on the straight line, rotation by slerp."""
    r0, r1 = start[:3, :3], end[:3, :3]
    w = pin.log3(r0.T @ r1)
    poses = []
    for s in np.linspace(0.0, 1.0, n):
        t = np.eye(4)
        t[:3, :3] = r0 @ pin.exp3(s * w)
        t[:3, 3] = (1.0 - s) * start[:3, 3] + s * end[:3, 3]
        poses.append(t)
    return poses


def _node_count(start: NDArray[np.float64], end: NDArray[np.float64], step_m: float, step_rad: float) -> int:
    dist = float(np.linalg.norm(end[:3, 3] - start[:3, 3]))
    ang = float(np.linalg.norm(pin.log3(start[:3, :3].T @ end[:3, :3])))
    return max(2, int(np.ceil(max(dist / step_m, ang / step_rad))) + 1)


def _path_length(poses: Sequence[NDArray[np.float64]]) -> float:
    p = np.array([t[:3, 3] for t in poses])
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _segment_distance(points: NDArray[np.float64], polyline: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of each point (N x 3) to a polyline (K x 3)."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    ap = points[:, None, :] - a[None, :, :]
    u = np.clip(np.sum(ap * ab[None], axis=2) / denom[None], 0.0, 1.0)
    closest = a[None] + u[..., None] * ab[None]
    distances: NDArray[np.float64] = np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)
    return distances


def pose_path_segment(
    robot: RobotDescription,
    q0: NDArray[np.float64],
    poses: Sequence[NDArray[np.float64]],
    *,
    ik: IkSolver | None = None,
    speed_scale: float = DEFAULT_SPEED_SCALE,
    tcp_speed: float = DEFAULT_TCP_SPEED,
    max_node_jump: float = 0.6,
    deviation_tol: float = 0.003,
    period: float = SAMPLE_PERIOD,
) -> Segment:
    """Timed joint trajectory whose TCP follows ``poses`` (already dense: neighbours close together).

    The first pose must be where the TCP is at ``q0`` (within 1 mm). Raises PathError or
    UnreachableError.
    """
    solver = ik if ik is not None else IkSolver(robot)
    q_prev = np.asarray(q0, dtype=float)
    here = solver.tcp_pose(q_prev)
    if np.linalg.norm(here[:3, 3] - poses[0][:3, 3]) > 1e-3:
        raise PathError(
            f"the path starts at {np.round(poses[0][:3, 3], 4).tolist()} but the TCP is at "
            f"{np.round(here[:3, 3], 4).tolist()}"
        )
    nodes = [q_prev]
    for k, pose in enumerate(poses[1:], start=1):
        guess = 2.0 * q_prev - nodes[-2] if len(nodes) > 1 else q_prev  # first-order extrapolation
        q = solver.solve_near(
            pose, q_prev, max_joint_jump=max_node_jump, guess=guess, loose=k < len(poses) - 1
        )
        jump = float(np.max(np.abs(q - q_prev)))
        if jump > max_node_jump:
            raise PathError(
                f"no continuous joint path: joint jump of {jump:.2f} rad at node {k} of "
                f"{len(poses) - 1} (TCP {np.round(pose[:3, 3], 3).tolist()}); singular or out of reach"
            )
        nodes.append(q)
        q_prev = q
    length = _path_length(poses)
    traj = time_path(
        np.array(nodes),
        robot.limits,
        speed_scale,
        period,
        path_speed_limit=tcp_speed * speed_scale,
        path_length=length,
    )
    sampled = tcp_poses(traj.q[::3], robot.tcp_offset)[:, :3, 3]
    dev = float(np.max(_segment_distance(sampled, np.array([t[:3, 3] for t in poses]))))
    if dev > deviation_tol:
        raise PathError(f"the timed path strays {dev * 1000:.1f} mm from the intended TCP path")
    return traj


def plan_pose_path(
    robot: RobotDescription, q0: NDArray[np.float64], poses: Sequence[NDArray[np.float64]], **kwargs: Any
) -> JointTrajectory:
    """Timed joint trajectory whose TCP follows dense ``poses``; options as :func:`pose_path_segment`."""
    return pose_path_segment(robot, q0, poses, **kwargs).to_trajectory()


def linear_segment(
    robot: RobotDescription,
    q0: NDArray[np.float64],
    target_tcp: NDArray[np.float64],
    *,
    ik: IkSolver | None = None,
    speed_scale: float = DEFAULT_SPEED_SCALE,
    tcp_speed: float = DEFAULT_TCP_SPEED,
    step_m: float = DEFAULT_STEP_M,
    step_rad: float = DEFAULT_STEP_RAD,
    max_node_jump: float = 0.6,
    deviation_tol: float = 0.003,
    period: float = SAMPLE_PERIOD,
) -> Segment:
    """:func:`plan_linear_move` as arrays."""
    target = np.asarray(target_tcp, dtype=float)
    if target.shape != (4, 4) or not np.all(np.isfinite(target)):
        raise ValueError(f"target_tcp must be a finite 4x4 matrix, got {target!r:.60}")
    solver = ik if ik is not None else IkSolver(robot)
    start = solver.tcp_pose(np.asarray(q0, dtype=float))
    poses = interpolate_poses(start, target, _node_count(start, target, step_m, step_rad))
    poses[0] = start
    return pose_path_segment(
        robot,
        q0,
        poses,
        ik=solver,
        speed_scale=speed_scale,
        tcp_speed=tcp_speed,
        max_node_jump=max_node_jump,
        deviation_tol=deviation_tol,
        period=period,
    )


def plan_linear_move(
    robot: RobotDescription, q0: NDArray[np.float64], target_tcp: NDArray[np.float64], **kwargs: Any
) -> JointTrajectory:
    """Straight-line TCP move from where the TCP is at ``q0`` to ``target_tcp`` (rotation by slerp).

    Keyword options as :func:`linear_segment` (ik, speed_scale, tcp_speed, step_m, step_rad,
    max_node_jump, deviation_tol, period). Raises PathError, UnreachableError, ValueError.
    """
    return linear_segment(robot, q0, target_tcp, **kwargs).to_trajectory()


__all__ = [
    "PathError",
    "UnreachableError",
    "interpolate_poses",
    "linear_segment",
    "plan_linear_move",
    "plan_pose_path",
    "pose_path_segment",
]
