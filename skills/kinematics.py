"""Batched UR5e forward kinematics (numpy, DH closed form) and tool-pose helpers for the planners.

The plan checks need the TCP and flange at every sample of a trajectory; one pinocchio call per
sample costs microseconds of Python overhead each, so the checks use this vectorised DH product
instead (tested against the pinocchio model in tests/skills/test_kinematics.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hal.robot import UR5E_DH_A, UR5E_DH_ALPHA, UR5E_DH_D

_A = np.asarray(UR5E_DH_A)
_D = np.asarray(UR5E_DH_D)
_CA = np.cos(np.asarray(UR5E_DH_ALPHA))
_SA = np.sin(np.asarray(UR5E_DH_ALPHA))


def flange_frames(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Flange origin and axes (each N x 3: p, x, y, z) of joint samples ``q`` (N x 6).

    The DH chain T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) applied to frame columns as
    vectors, so each joint costs a handful of array operations instead of a batched 4x4 product.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    p = np.zeros((n, 3))
    x = np.zeros((n, 3))
    y = np.zeros((n, 3))
    z = np.zeros((n, 3))
    x[:, 0] = y[:, 1] = z[:, 2] = 1.0
    cq, sq = np.cos(q), np.sin(q)
    for i in range(6):
        c, s_ = cq[:, i : i + 1], sq[:, i : i + 1]
        if _D[i] != 0.0:
            p = p + _D[i] * z
        xn = c * x + s_ * y
        yn = c * y - s_ * x
        if _A[i] != 0.0:
            p = p + _A[i] * xn
        x = xn
        if abs(_SA[i]) > 0.5:  # alpha = +-pi/2: y <- sa z, z <- -sa y
            y, z = _SA[i] * z, -_SA[i] * yn
        else:
            y = yn
    return p, x, y, z


def flange_poses(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Flange poses (N x 4 x 4) of joint samples ``q`` (N x 6)."""
    p, x, y, z = flange_frames(q)
    t = np.zeros((p.shape[0], 4, 4))
    t[:, :3, 0], t[:, :3, 1], t[:, :3, 2], t[:, :3, 3] = x, y, z, p
    t[:, 3, 3] = 1.0
    return t


def tool_points(
    q: NDArray[np.float64],
    tcp_offset: float,
    n_points: int = 5,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points along the gripper (N x n_points x 3, flange to TCP) and the TCP positions (N x 3)."""
    origin, _, _, z = flange_frames(q)
    s = np.linspace(0.0, tcp_offset, n_points)
    pts = origin[:, None, :] + s[None, :, None] * z[:, None, :]
    return pts, pts[:, -1, :]


def tcp_poses(q: NDArray[np.float64], tcp_offset: float) -> NDArray[np.float64]:
    """TCP poses (N x 4 x 4): the flange moved ``tcp_offset`` along its z axis."""
    f = flange_poses(q)
    f[:, :3, 3] += tcp_offset * f[:, :3, 2]
    return f


def tool_down_pose(
    position: NDArray[np.float64], yaw: float, tilt: float = 0.0, tilt_axis: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """TCP pose with the gripper pointing down, turned by ``yaw`` about world z, optionally tilted.

    At yaw 0 the tool x axis is world +x. ``tilt`` (rad) turns the whole tool about the horizontal
    ``tilt_axis`` (world frame) through the TCP, so the tool z axis leans away from straight down.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # columns: x=(c,s,0), y=(s,-c,0), z=down
    if tilt != 0.0:
        if tilt_axis is None:
            raise ValueError("a tilted tool pose needs tilt_axis")
        rot = axis_angle(np.asarray(tilt_axis, dtype=float), tilt) @ rot
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = position
    return t


def axis_angle(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation matrix of ``angle`` (rad) about the unit vector ``axis`` (Rodrigues)."""
    a = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    rotation: NDArray[np.float64] = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
    return rotation


def tool_yaw(pose: NDArray[np.float64]) -> float:
    """Heading of the tool x axis projected on the table (rad)."""
    return float(np.arctan2(pose[1, 0], pose[0, 0]))


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return float(np.pi - (np.pi - a) % (2.0 * np.pi))
