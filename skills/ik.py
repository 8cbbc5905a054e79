"""Damped-least-squares inverse kinematics of the TCP on the pinocchio UR5e model.

:meth:`IkSolver.solve` starts from the current configuration (the solution a continuous motion
wants), then from a few fixed seeds, keeps the converged solutions inside the joint limits and
returns the one closest to the current configuration. It raises :class:`UnreachableError` naming
the pose and the best residual when no seed converges.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from hal.robot import HOME_Q, RobotDescription


class UnreachableError(Exception):
    """No joint configuration within the limits puts the TCP at the pose."""

    def __init__(self, pose: NDArray[np.float64], residual: float, why: str = "") -> None:
        p = np.asarray(pose)
        self.pose = p
        self.residual = residual
        msg = (
            f"TCP pose unreachable: position ({p[0, 3]:.3f}, {p[1, 3]:.3f}, {p[2, 3]:.3f}) m, "
            f"tool z ({p[0, 2]:.2f}, {p[1, 2]:.2f}, {p[2, 2]:.2f}); best residual {residual:.4f}"
        )
        super().__init__(msg + (f" ({why})" if why else ""))
        self.why = why

    def __reduce__(self) -> tuple[type[UnreachableError], tuple[NDArray[np.float64], float, str]]:
        return type(self), (self.pose, self.residual, self.why)  # survives a worker process's pickling


def _default_seeds() -> tuple[NDArray[np.float64], ...]:
    home = np.array(HOME_Q)
    seeds = [home]
    for pan in (np.pi / 2, 3 * np.pi / 2, np.pi / 4 + np.pi, -np.pi / 4 + np.pi):
        q = home.copy()
        q[0] = pan
        seeds.append(q)
    seeds.append(np.array([np.pi, -2.0, 2.0, -1.6, -1.5708, 0.0]))  # low and far
    seeds.append(np.array([np.pi, -1.0, 1.0, -1.6, -1.5708, 0.0]))  # high and near
    return tuple(seeds)


class IkSolver:
    """DLS IK for the ``tcp`` frame; one solver per thread (it owns a pinocchio Data)."""

    def __init__(
        self,
        robot: RobotDescription,
        *,
        damping: float = 1e-3,
        max_iterations: int = 60,
        position_tolerance: float = 1e-5,
        rotation_tolerance: float = 1e-4,
        max_step: float = 0.5,
        seeds: Sequence[NDArray[np.float64]] | None = None,
    ) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.create_data()
        self.frame = robot.tcp_frame_id
        self.damping = damping
        self.max_iterations = max_iterations
        self.position_tolerance = position_tolerance
        self.rotation_tolerance = rotation_tolerance
        self.max_step = max_step
        self.seeds = tuple(
            np.asarray(s, dtype=float) for s in (seeds if seeds is not None else _default_seeds())
        )
        self.lower = np.asarray(robot.limits.lower)
        self.upper = np.asarray(robot.limits.upper)

    # ------------------------------------------------------------------ one seed

    def _descend(
        self,
        target: pin.SE3,
        q0: NDArray[np.float64],
        loose: bool = False,
    ) -> tuple[NDArray[np.float64], float, bool]:
        """Iterate DLS from ``q0``; returns (q, residual norm, converged). ``loose``: 10x the tolerances."""
        q = np.clip(q0, self.lower, self.upper)
        lam2 = self.damping**2 * np.eye(6)
        k = 100.0 if loose else 1.0
        pt2, rt2 = k * self.position_tolerance**2, k * self.rotation_tolerance**2
        model, data, frame = self.model, self.data, self.frame
        err2 = np.inf
        for _ in range(self.max_iterations):
            pin.computeJointJacobians(model, data, q)  # forward kinematics and joint Jacobians in one pass
            pin.updateFramePlacement(model, data, frame)
            e = pin.log6(data.oMf[frame].actInv(target)).vector  # error in the TCP (local) frame
            ep, er = float(e[:3] @ e[:3]), float(e[3:] @ e[3:])
            if ep < pt2 and er < rt2:
                return q, float(np.sqrt(ep + er)), True
            err2 = ep + er
            jac = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2, e)
            n2 = float(dq @ dq)
            if n2 > self.max_step**2:
                dq *= self.max_step / np.sqrt(n2)
            q = np.clip(q + dq, self.lower, self.upper)
        return q, float(np.sqrt(err2)), False

    def _nearest_equivalent(self, q: NDArray[np.float64], ref: NDArray[np.float64]) -> NDArray[np.float64]:
        """Shift joints by multiples of 2 pi towards ``ref`` where the limits allow (same pose)."""
        cand = q + 2 * np.pi * np.round((ref - q) / (2 * np.pi))
        ok = (cand >= self.lower) & (cand <= self.upper)
        return np.where(ok, cand, q)

    def tcp_pose(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """TCP pose (4x4) at ``q`` with this solver's workspace (cheaper than the batched FK for one pose)."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return np.asarray(self.data.oMf[self.frame].homogeneous)

    # ------------------------------------------------------------------ public

    def solve(
        self,
        target_tcp: NDArray[np.float64],
        q_current: NDArray[np.float64],
        *,
        exhaustive: bool = False,
        max_joint_jump: float = 1.5,
    ) -> NDArray[np.float64]:
        """Joint configuration that puts the TCP at ``target_tcp`` (4x4), closest to ``q_current``.

        Tries ``q_current`` first; unless ``exhaustive``, a converged solution whose largest joint
        change is under ``max_joint_jump`` (rad) is returned at once. Otherwise all seeds are tried
        and the closest converged solution wins. Raises UnreachableError, ValueError on bad input.
        """
        t = np.asarray(target_tcp, dtype=float)
        qc = np.asarray(q_current, dtype=float)
        if t.shape != (4, 4) or not np.all(np.isfinite(t)):
            raise ValueError(f"target_tcp must be a finite 4x4 matrix, got shape {t.shape}")
        if qc.shape != (6,) or not np.all(np.isfinite(qc)):
            raise ValueError(f"q_current must be 6 finite joint angles, got {qc!r}")
        rot = t[:3, :3]
        if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            raise ValueError("target_tcp rotation is not a rotation matrix")
        return self.solve_near(t, qc, exhaustive=exhaustive, max_joint_jump=max_joint_jump)

    def solve_near(
        self,
        target_tcp: NDArray[np.float64],
        q_current: NDArray[np.float64],
        *,
        exhaustive: bool = False,
        max_joint_jump: float = 1.5,
        guess: NDArray[np.float64] | None = None,
        loose: bool = False,
    ) -> NDArray[np.float64]:
        """:meth:`solve` without the input validation, for planners that built the pose themselves.

        ``guess`` replaces ``q_current`` as the first seed (an extrapolation along a path); ``loose``
        accepts 10x the tolerances (0.1 mm, 1 mrad), enough for the inner nodes of a path.
        """
        t, qc = target_tcp, q_current
        target = pin.SE3(t[:3, :3], t[:3, 3])
        solutions: list[NDArray[np.float64]] = []
        best_residual = np.inf
        for k, seed in enumerate((qc if guess is None else guess, *self.seeds)):
            q, residual, ok = self._descend(target, seed, loose)
            best_residual = min(best_residual, residual)
            if not ok:
                continue
            q = self._nearest_equivalent(q, qc)
            if k == 0 and not exhaustive and np.max(np.abs(q - qc)) < max_joint_jump:
                return q
            solutions.append(q)
        if not solutions:
            raise UnreachableError(t, best_residual, "no seed converged inside the joint limits")
        return min(solutions, key=lambda s: float(np.sum((s - qc) ** 2)))
