"""Shoes that meet on the table: a top-down (plan view) pymunk step that lets a moving shoe shove the other.

The section physics (hal.sim.section) moves one shoe at a time, in its own cross-section plane, so a
topple, push or drop could roll it into the other shoe, where the two would overlap: frames no real
table shows, which perception cannot part. This module settles that in plan: the moving shoe's
footprint is driven from where it was to where the section physics left it (by joints to a moving
target, as the finger or the fall drives it: far harder than a resting shoe resists, far softer
than a wall), and every other shoe is a rigid footprint held to the table by Coulomb friction (the
top-down friction joints of pymunk's examples, their force capped at mu m g). A shoe in the way is
pushed and turned; the box's walls stop it, and then the moving shoe too. What comes back is how far
each shoe ended from where it was meant to be.

The moving footprint is its final one all the way (its outline changes as it rolls, which plan
view alone cannot follow), so contact begins a little early or late: centimetres of travel, not
whether a shoe hit its neighbour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk
from numpy.typing import NDArray

GRAVITY = 9.81
STEP_S = 1.0 / 240.0
SETTLE_S = 0.4
"""Time the pushed shoes get after the moving one has arrived, to come to rest against friction."""
TRAVEL_S = 0.3
"""Time the moving footprint takes from start to end (a topple or a push lasts about this long)."""
CONTACT_MARGIN = 0.002
"""Footprints closer than this count as touching (pymunk's collision slop is a fraction of it)."""


@dataclass(frozen=True)
class PlanPose:
    """Where a footprint is on the table: centre (x, y) and heading (rad, about z)."""

    x: float
    y: float
    yaw: float

    def moved_by(self, other: PlanPose) -> PlanMove:
        return PlanMove(other.x - self.x, other.y - self.y, float(np.remainder(other.yaw - self.yaw + np.pi,
                                                                                2 * np.pi) - np.pi))


@dataclass(frozen=True)
class PlanMove:
    """How far a footprint moved and turned (about its own centre)."""

    dx: float
    dy: float
    dyaw: float

    @property
    def distance(self) -> float:
        return float(np.hypot(self.dx, self.dy))


@dataclass(frozen=True)
class Footprint:
    """A shoe's outline in plan: a convex polygon about its centre (N x 2, metres) at ``pose``."""

    outline: NDArray[np.float64]
    pose: PlanPose
    mass: float = 0.25
    friction: float = 0.6
    """Coulomb friction coefficient against the table."""

    @classmethod
    def of_points(cls, points: NDArray[np.float64], yaw: float, mass: float = 0.25,
                  friction: float = 0.6) -> Footprint:
        """The convex footprint of plan points (world xy), about their bounding-box centre, heading ``yaw``."""
        pts = np.asarray(points, dtype=float)[:, :2]
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        c, s = np.cos(-yaw), np.sin(-yaw)
        local = (pts - centre) @ np.array([[c, s], [-s, c]])
        return cls(_convex_hull(local), PlanPose(float(centre[0]), float(centre[1]), float(yaw)), mass, friction)

    def corners(self, pose: PlanPose | None = None) -> NDArray[np.float64]:
        """The outline in world xy (at ``pose``, default its own)."""
        p = self.pose if pose is None else pose
        c, s = np.cos(p.yaw), np.sin(p.yaw)
        world: NDArray[np.float64] = self.outline @ np.array([[c, s], [-s, c]]) + np.array([p.x, p.y])
        return world


def _convex_hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Andrew's monotone chain, counter-clockwise, no repeated end point."""
    pts = sorted({(round(float(x), 6), round(float(y), 6)) for x, y in points})
    if len(pts) < 3:
        raise ValueError(f"a footprint needs at least 3 distinct points, got {len(pts)}")

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    upper: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _may_meet(moving: Footprint, start: PlanPose, others: Sequence[Footprint]) -> bool:
    """Cheap test: could the moving footprint, on its way from ``start``, come near any other?"""
    r = float(np.max(np.linalg.norm(moving.outline, axis=1)))
    a = np.array([start.x, start.y])
    b = np.array([moving.pose.x, moving.pose.y])
    ab = b - a
    for other in others:
        c = np.array([other.pose.x, other.pose.y])
        t = 0.0 if float(ab @ ab) < 1e-12 else float(np.clip((c - a) @ ab / (ab @ ab), 0.0, 1.0))
        reach = r + float(np.max(np.linalg.norm(other.outline, axis=1))) + CONTACT_MARGIN
        if float(np.linalg.norm(a + t * ab - c)) < reach:
            return True
    return False


Segment = tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class Shove:
    """What the contact did: how far the moving shoe ended from where it was driven (blocked by a shoe
    pinned against a wall, say; zero when nothing stood in its way), and how far each other shoe moved."""

    moving: PlanMove
    others: tuple[PlanMove, ...]


STILL = PlanMove(0.0, 0.0, 0.0)


def shove(moving: Footprint, start: PlanPose, others: Sequence[Footprint],
          walls: Sequence[Segment] = ()) -> Shove:
    """Drive ``moving`` from ``start`` to its own pose among ``others`` and ``walls`` (fixed segments: the
    box's outer walls); where each ends.

    The moving footprint follows its target through a joint of ``DRIVE_N`` newtons: it pushes a shoe
    aside (mu m g is about a newton and a half) but not through a wall.
    """
    if not others or not _may_meet(moving, start, others):
        return Shove(STILL, tuple(STILL for _ in others))
    space = pymunk.Space()
    space.collision_slop = CONTACT_MARGIN / 4
    for a, b in walls:
        wall = pymunk.Segment(space.static_body, a, b, 0.002)
        wall.friction = 0.5
        space.add(wall)
    target = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    target.position, target.angle = (start.x, start.y), start.yaw
    driven = _footprint_body(space, moving, start)
    for joint in (pymunk.PivotJoint(target, driven, (0.0, 0.0), (0.0, 0.0)), pymunk.GearJoint(target, driven, 0.0, 1.0)):
        joint.max_force = DRIVE_N if isinstance(joint, pymunk.PivotJoint) else DRIVE_N * _radius(moving)
        joint.max_bias = DRIVE_SPEED
        space.add(joint)
    space.add(target)
    bodies = []
    for other in others:
        body = _footprint_body(space, other, other.pose)
        _hold_to_table(space, body, other)
        bodies.append(body)
    turn = float(np.remainder(moving.pose.yaw - start.yaw + np.pi, 2 * np.pi) - np.pi)
    target.velocity = ((moving.pose.x - start.x) / TRAVEL_S, (moving.pose.y - start.y) / TRAVEL_S)
    target.angular_velocity = turn / TRAVEL_S
    for _ in range(round(TRAVEL_S / STEP_S)):
        space.step(STEP_S)
    target.velocity, target.angular_velocity = (0.0, 0.0), 0.0
    target.position, target.angle = (moving.pose.x, moving.pose.y), moving.pose.yaw
    for _ in range(round(SETTLE_S / STEP_S)):
        space.step(STEP_S)
    return Shove(moving.pose.moved_by(_pose(driven)),
                 tuple(other.pose.moved_by(_pose(b)) for other, b in zip(others, bodies, strict=True)))


DRIVE_N = 20.0
"""Force (N) the finger or the fall drives the moving shoe with in plan: over ten times the friction
that holds a resting shoe, far below what would push a shoe through the box's wall."""
DRIVE_SPEED = 1.0
"""Fastest (m/s) the drive corrects the moving shoe's lag behind its target."""


def _footprint_body(space: pymunk.Space, footprint: Footprint, pose: PlanPose) -> pymunk.Body:
    body = pymunk.Body()
    body.position, body.angle = (pose.x, pose.y), pose.yaw
    shape = pymunk.Poly(body, footprint.outline.tolist())
    shape.mass = footprint.mass
    shape.friction = 0.5
    space.add(body, shape)
    return body


def _pose(body: pymunk.Body) -> PlanPose:
    return PlanPose(float(body.position.x), float(body.position.y), float(body.angle))


def _radius(footprint: Footprint) -> float:
    return float(np.mean(np.linalg.norm(footprint.outline, axis=1)))


def _hold_to_table(space: pymunk.Space, body: pymunk.Body, footprint: Footprint) -> None:
    """Coulomb friction with the table in a top-down space: a pivot and a gear joint to the static body
    whose forces are capped at mu m g (and mu m g times the footprint's mean radius for the turn)."""
    force = footprint.friction * footprint.mass * GRAVITY
    radius = _radius(footprint)
    pivot = pymunk.PivotJoint(space.static_body, body, (0.0, 0.0), (0.0, 0.0))
    pivot.max_bias = 0.0
    pivot.max_force = force
    gear = pymunk.GearJoint(space.static_body, body, 0.0, 1.0)
    gear.max_bias = 0.0
    gear.max_force = force * radius
    space.add(pivot, gear)
