"""Checks every plan passes before anything moves: limits, table, box walls, workspace, numbers.

:func:`check_plan` returns the list of problems (empty = the plan may run); planners refuse a plan
with problems. The gripper is modelled as a capsule from the flange to the TCP; a held shoe as a
segment reaching ``holding_depth`` below the TCP; the box as four wall slabs of the perceived box.
Motions marked ``contact`` may touch the walls (the shoe rests on the rim in contact_place) but the
gripper never goes below the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedBox
from hal.robot import RobotDescription
from skills.kinematics import flange_frames
from skills.plan import ArmMotion, GripperAction, MotionPlan
from skills.trajectory import SAMPLE_PERIOD


@dataclass(frozen=True)
class CheckConfig:
    """Margins and bounds of the plan checks (metres, fractions)."""

    table_margin: float = 0.003
    """The gripper (its lowest point, the TCP at the fingertips) stays this far above the table."""
    gripper_radius: float = 0.025
    wall_thickness: float = 0.004
    wall_margin: float = 0.003
    reach_min: float = 0.18
    """Smallest horizontal distance of the TCP from the base axis (keeps clear of the robot's own base)."""
    reach_max: float = 0.90
    z_max: float = 0.95
    limit_tolerance: float = 0.05
    """Relative slack on velocity/acceleration measured by finite differences of the samples."""
    max_sample_gap: float = SAMPLE_PERIOD + 1e-6
    continuity_tol: float = 1e-4


DEFAULT_CHECKS = CheckConfig()


@dataclass(frozen=True)
class _Shell:
    """The box walls as a hollow rectangle: floor centre, axes, inner half sizes, wall thickness, height."""

    centre: NDArray[np.float64]
    rot: NDArray[np.float64]
    half: NDArray[np.float64]
    thickness: float
    height: float

    @classmethod
    def of(cls, box: PerceivedBox, thickness: float) -> _Shell:
        x, y = np.asarray(box.x_axis, dtype=float), np.asarray(box.y_axis, dtype=float)
        rot = np.column_stack([x, y, np.array([0.0, 0.0, 1.0])])
        return cls(
            np.asarray(box.center, dtype=float),
            rot,
            np.array(box.size[:2], dtype=float) / 2.0,
            thickness,
            float(box.size[2]),
        )

    def distance(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Smallest distance from each row of points (N x K x 3) to the walls (N)."""
        local = (points - self.centre) @ self.rot
        ax, ay, z = np.abs(local[..., 0]), np.abs(local[..., 1]), local[..., 2]
        hx, hy, t = self.half[0], self.half[1], self.thickness
        out = np.hypot(
            np.maximum(ax - hx - t, 0.0), np.maximum(ay - hy - t, 0.0)
        )  # outside the outer rectangle
        inside = np.minimum(hx - ax, hy - ay)  # > 0: inside the inner rectangle
        horizontal = np.where(inside > 0.0, inside, out)
        vertical = np.maximum(z - self.height, 0.0) + np.maximum(-z, 0.0)
        distances: NDArray[np.float64] = np.min(np.hypot(horizontal, vertical), axis=1)
        return distances


def check_plan(
    plan: MotionPlan,
    robot: RobotDescription,
    *,
    table_z: float = 0.0,
    box: PerceivedBox | None = None,
    q_start: NDArray[np.float64] | None = None,
    config: CheckConfig = DEFAULT_CHECKS,
) -> list[str]:
    """Every reason the plan must not run (an empty list when it may).

    Checked per motion: finite numbers; times from 0, increasing, no gap above the sample period;
    continuity with the previous motion (and with ``q_start``); joint position, velocity and
    acceleration limits; the gripper capsule and a held shoe above the table; the gripper and a
    held shoe outside the box walls unless the motion is a contact motion; the TCP inside the
    workspace (reach and height bounds).
    """
    problems: list[str] = []
    lim = robot.limits
    lower, upper = np.asarray(lim.lower), np.asarray(lim.upper)
    vmax = np.asarray(lim.velocity) * (1 + config.limit_tolerance)
    amax = np.asarray(lim.acceleration) * (1 + config.limit_tolerance)
    shell = _Shell.of(box, config.wall_thickness) if box is not None else None
    prev_q = None if q_start is None else np.asarray(q_start, dtype=float)
    if prev_q is not None and (prev_q.shape != (6,) or not np.all(np.isfinite(prev_q))):
        return [f"start configuration is not 6 finite values: {q_start!r:.80}"]
    if not plan.steps:
        return ["the plan has no steps"]
    if not np.isfinite(plan.robot_time_s):
        problems.append(f"robot time {plan.robot_time_s} is not finite")

    motions = [(i, s) for i, s in enumerate(plan.steps) if isinstance(s, ArmMotion)]
    for i, step in enumerate(plan.steps):
        if isinstance(step, GripperAction) and not (0.0 <= step.pressure <= 1.0):
            problems.append(f"step {i} ({step.purpose}): gripper pressure {step.pressure} outside 0..1")

    good: list[tuple[int, ArmMotion]] = []
    for i, m in motions:
        seg, name = m.segment, f"step {i} ({m.purpose})"
        t, q, qd = np.asarray(seg.t), np.asarray(seg.q), np.asarray(seg.qd)
        if q.ndim != 2 or q.shape[1] != 6 or len(t) != len(q) or qd.shape != q.shape:
            problems.append(f"{name}: malformed samples t{t.shape} q{q.shape} qd{qd.shape}")
            continue
        if not (
            np.all(np.isfinite(t))
            and np.all(np.isfinite(q))
            and np.all(np.isfinite(qd))
            and np.isfinite(m.holding_depth)
        ):
            problems.append(f"{name}: contains NaN or infinite values")
            continue
        if abs(t[0]) > 1e-9 or np.any(np.diff(t) <= 0):
            problems.append(f"{name}: times must start at 0 and increase strictly")
        elif len(t) > 1 and np.max(np.diff(t)) > config.max_sample_gap:
            problems.append(
                f"{name}: sample gap {np.max(np.diff(t)) * 1000:.1f} ms exceeds "
                f"{config.max_sample_gap * 1000:.1f} ms"
            )
        if prev_q is not None and np.max(np.abs(q[0] - prev_q)) > config.continuity_tol:
            problems.append(
                f"{name}: starts {np.max(np.abs(q[0] - prev_q)):.4f} rad away from where the "
                f"previous motion (or the arm) is"
            )
        prev_q = q[-1]
        low, high = q < lower - 1e-9, q > upper + 1e-9
        if np.any(low | high):
            j = int(np.argmax(np.any(low | high, axis=0)))
            problems.append(f"{name}: joint {j} leaves its position limits")
        if len(t) > 1:
            dt = np.diff(t)
            v = np.diff(q, axis=0) / dt[:, None]
            over = np.abs(v) > vmax
            if np.any(over) or np.any(np.abs(qd) > vmax):
                j = int(np.argmax(np.any(over, axis=0) | np.any(np.abs(qd) > vmax, axis=0)))
                problems.append(
                    f"{name}: joint {j} exceeds its velocity limit "
                    f"({float(np.max(np.abs(v[:, j]))):.2f} > {lim.velocity[j]:.2f} rad/s)"
                )
            if len(t) > 2:
                a = np.diff(v, axis=0) / ((dt[1:] + dt[:-1]) / 2)[:, None]
                if np.any(np.abs(a) > amax):
                    j = int(np.argmax(np.any(np.abs(a) > amax, axis=0)))
                    problems.append(
                        f"{name}: joint {j} exceeds its acceleration limit "
                        f"({float(np.max(np.abs(a[:, j]))):.2f} > {lim.acceleration[j]:.2f} rad/s^2)"
                    )
        good.append((i, m))

    if not good:
        return problems
    # One batched pass over all samples of all motions (numpy call overhead dominates per motion).
    seg_q = [m.segment.q for _, m in good]
    counts = np.array([len(q) for q in seg_q])
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    origin, _, _, axis = flange_frames(np.concatenate(seg_q))
    s = np.linspace(0.0, robot.tcp_offset, 5)
    tool = origin[:, None, :] + s[None, :, None] * axis[:, None, :]
    tip = tool[:, -1, :]
    depth = np.repeat([m.holding_depth for _, m in good], counts)
    lowest = np.minimum.reduceat(np.min(tool[..., 2], axis=1), offsets)
    held_low = np.minimum.reduceat(tip[:, 2] - depth, offsets)
    r = np.linalg.norm(tip[:, :2], axis=1)
    r_min, r_max = np.minimum.reduceat(r, offsets), np.maximum.reduceat(r, offsets)
    z_top = np.maximum.reduceat(tip[:, 2], offsets)
    gripper_wall = np.full(len(tip), np.inf)
    held_wall = np.full(len(tip), np.inf)
    if shell is not None and box is not None:
        # Only samples whose gripper comes near the box can touch a wall.
        reach = (
            config.gripper_radius
            + config.wall_margin
            + 0.5 * float(np.hypot(box.size[0], box.size[1]))
            + robot.tcp_offset
            + 0.02
        )
        near = np.linalg.norm(tip[:, :2] - np.asarray(box.center, dtype=float)[:2], axis=1) < reach
        if np.any(near):
            gripper_wall[near] = shell.distance(tool[near])
            held = near & (depth > 0)
            if np.any(held):
                held_pts = np.repeat(tip[held][:, None, :], 4, axis=1)
                held_pts[..., 2] -= np.linspace(0.0, 1.0, 4)[None, :] * depth[held][:, None]
                held_wall[held] = shell.distance(held_pts)
    gw, hw = np.minimum.reduceat(gripper_wall, offsets), np.minimum.reduceat(held_wall, offsets)
    for k, (i, m) in enumerate(good):
        name = f"step {i} ({m.purpose})"
        if lowest[k] < table_z + config.table_margin:
            problems.append(
                f"{name}: the gripper goes below the table plane (lowest point "
                f"{(lowest[k] - table_z) * 1000:.1f} mm from the table)"
            )
        if m.holding_depth > 0 and held_low[k] < table_z - 1e-3:
            problems.append(f"{name}: the held shoe would be pushed into the table")
        if r_max[k] > config.reach_max or r_min[k] < config.reach_min or z_top[k] > table_z + config.z_max:
            problems.append(
                f"{name}: the TCP leaves the workspace (reach {r_min[k]:.3f}..{r_max[k]:.3f} m, "
                f"height up to {z_top[k] - table_z:.3f} m)"
            )
        if shell is not None and not m.contact:
            if gw[k] < config.gripper_radius + config.wall_margin:
                problems.append(
                    f"{name}: the gripper passes through a box wall (closest {gw[k] * 1000:.1f} mm)"
                )
            elif hw[k] < config.wall_margin:
                problems.append(f"{name}: the held shoe passes through a box wall")
    return problems
