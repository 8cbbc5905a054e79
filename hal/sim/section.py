"""Cross-section physics of one shoe (pymunk, SI units): topple, push, drop over a box wall, settle.

The section plane is perpendicular to the shoe's heel-toe axis X: ``y`` horizontal, ``z`` up, the
table at ``z = 0``. A shoe is one rigid body whose shapes are its catalogue section (sole + upper
polygons in shoe (y, z) coordinates, mass given to the *shapes* so the centre of gravity is where
the polygons put it). Its pose is :class:`SectionPose` (origin of the shoe frame and the roll about
X: roll 0 = top, +pi/2 turns shoe +Y up, as domain.scene.state_roll).

A commanded TCP path drives the soft gripper's closed fingers: a capsule ``FINGER_LENGTH`` long up
the tool axis from the TCP. The capsule is a light dynamic body pulled along the path by
force-limited joints from a kinematic target body, which is how the soft gripper's compliance
enters: when the shoe resists harder than the finger force, the finger gives way instead of
pushing through. Outcomes come only from this physics; randomness only from the sampled
:class:`SectionParams` (see :func:`sample_params`).

This module is physics only: bodies, the episode, contact, settling and the rest-state rule. What
path the finger is driven along comes from above: CellWorld projects the commanded TCP path
(:mod:`hal.sim.world`), the bench's experiments build theirs from the domain's geometry and motions
(:mod:`cell.bench.experiments`). No motion parameter of a skill is repeated here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np
import pymunk
from numpy.typing import NDArray
from pymunk._chipmunk import lib as _chipmunk  # pymunk==7.4.0 is pinned: its C step is used directly (_CP_STEP)

from domain.catalogue import BoxModel, ShoeModel
from domain.scene import Handedness, ShoeState, VisibleSide

GRAVITY = 9.81
DT = 1.0 / 300.0
FINGER_LENGTH = 0.10
FINGER_RADIUS = 0.011
FINGER_MASS = 0.05
DEFAULT_FINGER_FORCE = 12.0
"""Force (N) the closed soft fingers can exert before they buckle away (compliance of the gripper)."""
FINGER_STIFFNESS = 400.0
"""Bending stiffness (N/m) of the closed soft fingers at the tip: the TCP path pressed 5 mm into a
shoe pushes with 2 N, a 2 cm lag pulls with 8 N (up to the buckling force)."""
TABLE_ELASTICITY = 1.0
"""Restitution factor of the table and the box floor: 1.0 = the shoe file's restitution is the one against
them (0.5 halved it and left no bounce in a contact drop, the failure the paper saw with its springy and
stiff types)."""
FINGER_FRICTION = 0.7
"""Friction factor of the silicone fingertip (pymunk multiplies it with the contacted material's)."""
TRACE_PERIOD = 1.0 / 30.0
DAMPING = 0.5
"""Fraction of velocity a body keeps per second (pymunk space damping): the rolling and impact
losses of soft uppers that a rigid polygon lacks. 0.2 (earlier) also braked free fall and bounces
so much that contact drops never failed; contact-only damping cost too much Python per step.
"""
PLOUGH = 2.0
"""Grip of the fingertip on a dented upper: the finger-upper friction is multiplied by
(1 + PLOUGH * compliance). A soft upper wraps round the pressed-in tip (the paper's interference),
so the drag is not limited to Coulomb friction; a hard sole does not dent."""
NEST_SCALE = 1.0
"""Height scale pictures draw the first shoe with: its envelope (the pair's contact uses the
mid-length sections, ShoeModel.mid_height_fraction, see _shoe_body)."""

_EVERY = 3  # steps between updates of the finger's force cap
_CAT_TABLE, _CAT_SHOE, _CAT_FINGER, _CAT_PAIR = 0b0001, 0b0010, 0b0100, 0b1000
_T_STATIC, _T_SOLE, _T_UPPER, _T_FIRST, _T_FINGER, _T_MID, _T_FIRST_MID = 1, 2, 3, 4, 5, 6, 7  # collision types


# ----------------------------------------------------------------------------------------- values


@dataclass(frozen=True)
class SectionPose:
    """Shoe-frame origin (y, z) in the section plane and roll about the shoe X axis (rad)."""

    y: float
    z: float
    roll: float

    @property
    def z_axis(self) -> tuple[float, float]:
        """Shoe Z (sole -> upper) in section coordinates."""
        return -math.sin(self.roll), math.cos(self.roll)

    def transform(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Shoe (y, z) points -> section coordinates."""
        c, s = math.cos(self.roll), math.sin(self.roll)
        pts = np.asarray(points, dtype=float)
        return np.column_stack((self.y + c * pts[:, 0] - s * pts[:, 1], self.z + s * pts[:, 0] + c * pts[:, 1]))


def classify_roll(roll: float) -> tuple[ShoeState, bool | None]:
    """Rest state for a roll angle and, in the side state, whether shoe +Y looks up (domain.scene rule)."""
    z_up = math.cos(roll)
    if z_up > math.cos(math.radians(45)):
        return ShoeState.TOP, None
    if z_up < -math.cos(math.radians(45)):
        return ShoeState.BOTTOM, None
    return ShoeState.SIDE, math.sin(roll) > 0


def visible_side_for(plus_y_up: bool | None, handedness: Handedness) -> VisibleSide | None:
    if plus_y_up is None:
        return None
    outside_up = plus_y_up == (handedness is Handedness.LEFT)
    return VisibleSide.OUTSIDE if outside_up else VisibleSide.INSIDE


def rest_pose(shoe: ShoeModel, state: ShoeState, plus_y_up: bool = True, y: float = 0.0,
              floor_z: float = 0.0) -> SectionPose:
    """The pose of a shoe lying in ``state`` with its lowest point on the floor (not checked for stability)."""
    roll = {ShoeState.TOP: 0.0, ShoeState.BOTTOM: math.pi}.get(state, math.pi / 2 if plus_y_up else -math.pi / 2)
    pts = SectionPose(0.0, 0.0, roll).transform(np.array(shoe.outline))
    centre = 0.5 * (pts[:, 0].min() + pts[:, 0].max())
    return SectionPose(y - centre, floor_z - float(pts[:, 1].min()) + shoe.corner_radius, roll)


_ROLL_GRID = np.radians(np.arange(-1800, 1800) / 10.0)  # 0.1 deg steps over the full turn


@lru_cache(maxsize=256)
def _resting_roll(shoe: ShoeModel, start: float) -> float:
    """The roll a shoe put down at ``start`` rolls to: downhill on its centre-of-mass height."""
    hull = np.array(shoe.outline)
    com = np.array(shoe.com)
    c, s = np.cos(_ROLL_GRID)[:, None], np.sin(_ROLL_GRID)[:, None]
    height = (s * com[0] + c * com[1]).ravel() - (s * hull[:, 0] + c * hull[:, 1]).min(axis=1)
    i = int(np.argmin(np.abs((_ROLL_GRID - start + math.pi) % (2 * math.pi) - math.pi)))
    n = len(_ROLL_GRID)
    for _ in range(n):
        lower = min(((i - 1) % n, (i + 1) % n), key=lambda k: height[k])
        if height[lower] >= height[i] - 1e-12:
            break
        i = lower
    return float(_ROLL_GRID[i]) if abs(float(_ROLL_GRID[i]) - start) > math.radians(0.06) else start


def resting_pose(shoe: ShoeModel, state: ShoeState, plus_y_up: bool = True, y: float = 0.0,
                 floor_z: float = 0.0) -> SectionPose:
    """Where a shoe put down gently in ``state`` comes to rest: from the nominal roll of
    :func:`rest_pose` it rolls (quasi-statically, on its outline) downhill to the nearest local
    minimum of its centre-of-mass height. A shoe whose silhouette leaves it tilted in a state (a
    tapering upper: 96 deg on its side for one paper type) rests at that tilt, as the settled physics and
    a camera would see it; a state the file has unstable rolls on to the next stable one."""
    roll = _resting_roll(shoe, rest_pose(shoe, state, plus_y_up).roll)
    pts = SectionPose(0.0, 0.0, roll).transform(np.array(shoe.outline))
    centre = 0.5 * (pts[:, 0].min() + pts[:, 0].max())
    return SectionPose(y - centre, floor_z - float(pts[:, 1].min()) + shoe.corner_radius, roll)


@dataclass(frozen=True)
class SectionParams:
    """Physical parameters of one episode (sampled per trial; all SI / dimensionless).

    pymunk multiplies the friction (and elasticity) of the two shapes in contact, so the table and
    box values are factors on the shoe's own values: 1.0 means "the catalogue value is the shoe's
    coefficient against this surface".
    """

    sole_friction: float
    sole_elasticity: float
    upper_friction: float
    upper_elasticity: float
    upper_compliance: float
    finger_force: float = DEFAULT_FINGER_FORCE
    finger_friction: float = FINGER_FRICTION
    table_friction: float = 1.0
    table_elasticity: float = 0.5
    box_friction: float = 1.0
    box_elasticity: float = 0.5


def nominal_params(shoe: ShoeModel, box: BoxModel | None = None) -> SectionParams:
    """The catalogue means: the deterministic physics of a shoe type."""
    return SectionParams(shoe.sole_friction.mean, shoe.sole_elasticity.mean, shoe.upper_friction.mean,
                         shoe.upper_elasticity.mean, shoe.upper_compliance.mean, finger_friction=FINGER_FRICTION,
                         table_elasticity=TABLE_ELASTICITY,
                         box_friction=box.friction if box else 1.0, box_elasticity=box.elasticity if box else 0.5)


def sample_params(shoe: ShoeModel, rng: np.random.Generator, box: BoxModel | None = None) -> SectionParams:
    """One trial's parameters: every catalogue spread sampled, plus gripper force and table spreads."""
    base = nominal_params(shoe, box)
    return replace(base, sole_friction=shoe.sole_friction.sample(rng),
                   sole_elasticity=shoe.sole_elasticity.sample(rng),
                   upper_friction=shoe.upper_friction.sample(rng),
                   upper_elasticity=shoe.upper_elasticity.sample(rng),
                   upper_compliance=shoe.upper_compliance.sample(rng),
                   finger_force=float(np.clip(rng.normal(DEFAULT_FINGER_FORCE, 1.5), 6.0, 20.0)),
                   table_friction=float(np.clip(rng.normal(1.0, 0.05), 0.5, 1.5)),
                   box_friction=float(np.clip(rng.normal(base.box_friction, 0.05), 0.1, 1.5)))


@dataclass(frozen=True)
class FingerPath:
    """TCP samples projected into the section: time (s), fingertip (y, z) and tool-axis angle phi.

    The approach axis (flange -> tip) is ``(sin phi, -cos phi)``: phi = 0 points straight down. The
    finger capsule runs from the tip ``FINGER_LENGTH`` back up this axis.
    """

    t: NDArray[np.float64]
    y: NDArray[np.float64]
    z: NDArray[np.float64]
    phi: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = len(self.t)
        if n < 2 or not (len(self.y) == len(self.z) == len(self.phi) == n):
            raise ValueError("FingerPath needs >= 2 samples and equal-length t, y, z, phi")
        if np.any(np.diff(self.t) <= 0):
            raise ValueError("FingerPath times must increase strictly")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def at(self, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        tt = np.clip(t + self.t[0], self.t[0], self.t[-1])
        return np.interp(tt, self.t, self.y), np.interp(tt, self.t, self.z), np.interp(tt, self.t, self.phi)


@dataclass(frozen=True)
class BoxSection:
    """The box cut across its long side: inner width (y), wall height, wall thickness. Floor at z = 0.

    Section y runs along the box Y axis (from wall C at -width/2 to wall B at +width/2).
    """

    width: float
    height: float
    wall: float

    @classmethod
    def of(cls, box: BoxModel) -> BoxSection:
        return cls(box.size[1], box.size[2], box.wall)


@dataclass(frozen=True)
class TraceFrame:
    t: float
    shoe: SectionPose
    first: SectionPose | None
    finger: tuple[float, float, float] | None  # tip y, z, phi


@dataclass(frozen=True)
class SectionResult:
    """Where the episode left the shoe: rest state, placement, pose, and a trace for pictures."""

    state: ShoeState
    plus_y_up: bool | None
    visible_side: VisibleSide | None
    placement: str  # "table", "in_box", "on_edge", "fell_off"
    pose: SectionPose
    settled: bool
    time: float
    first_pose: SectionPose | None = None
    trace: tuple[TraceFrame, ...] = field(default=(), repr=False)
    box: BoxSection | None = None
    finger_force_n: float = 0.0
    """The largest pull of the finger's spring along the path (N): the force at the flange, what a
    wrench sensor reads when the finger pushes or rolls the shoe (0 without a finger)."""

    @property
    def label(self) -> str:
        """top / bottom / side-inside-up / side-outside-up."""
        if self.state is ShoeState.SIDE:
            return f"side-{self.visible_side}-up"
        return str(self.state)

    @property
    def z_axis(self) -> tuple[float, float]:
        return self.pose.z_axis


# ------------------------------------------------------------------------------------ the episode


def _shoe_body(space: pymunk.Space, shoe: ShoeModel, pose: SectionPose, params: SectionParams,
               first: bool = False) -> pymunk.Body:
    """The shoe as one rigid body: its envelope section (sole + upper, with the mass) meets the table,
    box and finger; its mid-length section (z scaled by ``mid_height_fraction``, massless) meets the
    other shoe's. The pair lies antiparallel, heel by toe, so where they touch each is its mid-length
    height: two envelopes would jam two shoes that fit in the box in 3D."""
    body = pymunk.Body()
    body.position = (pose.y, pose.z)
    body.angle = pose.roll
    shapes = []
    parts = [(p, shoe.sole_mass_fraction / len(shoe.sole), params.sole_friction, params.sole_elasticity, _T_SOLE)
             for p in shoe.sole]
    parts += [(p, (1.0 - shoe.sole_mass_fraction) / len(shoe.upper), params.upper_friction,
               params.upper_elasticity, _T_UPPER) for p in shoe.upper]
    f = shoe.mid_height_fraction
    for poly, fraction, friction, elasticity, kind in parts:
        shape = pymunk.Poly(body, poly, radius=shoe.corner_radius)
        shape.mass = max(fraction, 1e-4) * shoe.mass  # mass on the shape: CoG at the polygons' centroid
        shape.friction = friction
        shape.elasticity = elasticity
        shape.filter = pymunk.ShapeFilter(categories=_CAT_SHOE, mask=_CAT_TABLE | _CAT_FINGER)
        shape.collision_type = _T_FIRST if first else kind
        mid = pymunk.Poly(body, [(y, z * f) for y, z in poly], radius=shoe.corner_radius)
        mid.mass = 1e-6
        mid.friction = friction
        mid.elasticity = elasticity
        mid.filter = pymunk.ShapeFilter(categories=_CAT_PAIR, mask=_CAT_PAIR)
        mid.collision_type = _T_FIRST_MID if first else _T_MID
        shapes += [shape, mid]
    space.add(body, *shapes)
    return body


def _static_box(space: pymunk.Space, corners: tuple[float, float, float, float], friction: float,
                elasticity: float) -> None:
    y0, z0, y1, z1 = corners
    shape = pymunk.Poly(space.static_body, [(y0, z0), (y1, z0), (y1, z1), (y0, z1)])
    shape.friction = friction
    shape.elasticity = elasticity
    shape.filter = pymunk.ShapeFilter(categories=_CAT_TABLE)
    shape.collision_type = _T_STATIC
    space.add(shape)


def _finger(space: pymunk.Space, path: FingerPath, params: SectionParams,
            ) -> tuple[pymunk.Body, pymunk.Body, _FingerSpring]:
    target = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    y, z, phi = path.at(np.array([0.0]))
    target.position = (float(y[0]), float(z[0]))
    target.angle = float(phi[0])
    finger = pymunk.Body()
    finger.position = target.position
    finger.angle = target.angle
    # The TCP is the fingertip surface: the capsule's rounded end reaches it.
    shape = pymunk.Segment(finger, (0.0, FINGER_RADIUS), (0.0, FINGER_RADIUS + FINGER_LENGTH), FINGER_RADIUS)
    shape.mass = FINGER_MASS
    shape.friction = params.finger_friction * (1.0 + PLOUGH * params.upper_compliance)  # grip on a dented upper
    shape.elasticity = 0.0
    shape.filter = pymunk.ShapeFilter(categories=_CAT_FINGER, mask=_CAT_SHOE)
    shape.collision_type = _T_FINGER
    # The closed soft fingers bend like a spring (FINGER_STIFFNESS) up to the force where they buckle
    # (finger_force); a soft upper dents in series with them: compliance c leaves (1 - c) of the
    # stiffness and (1 - 0.7 c) of the force.
    c = params.upper_compliance
    stiffness = FINGER_STIFFNESS * (1.0 - c)
    force = params.finger_force * (1.0 - 0.7 * c)
    spring = pymunk.DampedSpring(target, finger, (0.0, 0.0), (0.0, 0.0), 0.0, stiffness,
                                 2.0 * math.sqrt(stiffness * FINGER_MASS))
    gear = pymunk.GearJoint(target, finger, 0.0, 1.0)
    gear.max_force = force * FINGER_LENGTH
    gear.max_bias = 4.0
    space.add(target, finger, shape, spring, gear)
    return target, finger, _FingerSpring(spring, stiffness, force)


@dataclass
class _FingerSpring:
    """The finger's spring, softened each step so its pull never exceeds the buckling force."""

    spring: pymunk.DampedSpring
    stiffness: float
    force: float

    def limit(self, target: pymunk.Body, finger: pymunk.Body) -> float:
        """Cap the spring's pull at the buckling force; returns the pull now (N): what the flange feels."""
        stretch = (target.position - finger.position).length
        self.spring.stiffness = self.stiffness if stretch * self.stiffness <= self.force else self.force / stretch
        return min(stretch * self.stiffness, self.force)


_CP_STEP: Callable[[Any, float], None] = _chipmunk.cpSpaceStep
"""Chipmunk's bare step. pymunk's ``Space.step`` adds Python bookkeeping for callbacks and deferred
adds/removes that an episode never uses (a third of its time). Call it as ``_CP_STEP(space._space, dt)``
and never keep the space's handle: an extra reference lets the space's shapes be freed before the
space (a crash in pymunk's space destructor)."""


def _pose(body: pymunk.Body) -> SectionPose:
    return SectionPose(float(body.position.x), float(body.position.y), float(body.angle))


def run_episode(shoe: ShoeModel, start: SectionPose, params: SectionParams, *,
                finger: FingerPath | None = None, box: BoxSection | None = None,
                first: SectionPose | None = None, handedness: Handedness = Handedness.RIGHT,
                max_time: float = 5.0, trace: bool = False, table: bool = True) -> SectionResult:
    """Simulate one section episode from ``start`` until the shoe rests (or ``max_time`` after the path).

    ``finger``: the commanded TCP path, if any; ``box``: the box cut (section y along box Y, centred
    at 0); ``first``: pose of a first shoe of the same type already lying in the box.
    """
    space = pymunk.Space()
    space.gravity = (0.0, -GRAVITY)
    space.collision_slop = 5e-4
    space.iterations = 12
    _static_box(space, (-2.0, -0.05, 2.0, 0.0), params.table_friction, params.table_elasticity)
    if box is not None:
        w, h, t = box.width, box.height, box.wall
        for y0 in (-w / 2 - t, w / 2):
            _static_box(space, (y0, 0.0, y0 + t, h), params.box_friction, params.box_elasticity)
    body = _shoe_body(space, shoe, start, params)
    first_body = _shoe_body(space, shoe, first, params, first=True) if first is not None else None
    space.damping = DAMPING
    target = finger_body = spring = None
    if finger is not None:
        target, finger_body, spring = _finger(space, finger, params)

    path_time = finger.duration if finger is not None else 0.0
    n_path = math.ceil(path_time / DT)
    velocities: list[tuple[float, float, float]] = []
    if finger is not None:
        # The kinematic target integrates its velocity exactly, so the velocities that carry it from
        # sample to sample are known in advance; pymunk is told only when they change (they are
        # piecewise constant along straight moves): attribute writes are the loop's Python cost.
        ys, zs, phis = finger.at(np.arange(0, n_path + 1, dtype=np.float64) * DT)
        vy, vz, spin = (np.round(np.diff(a) / DT, 9) for a in (ys, zs, phis))
        velocities = list(zip(vy.tolist(), vz.tolist(), spin.tolist(), strict=True))
    last_velocity: tuple[float, float, float] | None = None
    frames: list[TraceFrame] = []
    next_frame = 0.0
    still_since: float | None = None
    step, t = 0, 0.0
    end = path_time + max_time
    settled = False
    peak_force = 0.0
    while t < end:
        if target is not None:
            if step < n_path:
                v = velocities[step]
                if v != last_velocity:
                    target.velocity = (v[0], v[1])
                    target.angular_velocity = v[2]
                    last_velocity = v
                if step % _EVERY == 0:
                    pull = spring.limit(target, finger_body)  # type: ignore[union-attr, arg-type]
                    peak_force = max(peak_force, pull)
            elif step == n_path:  # path done: the gripper leaves the section
                target.velocity = (0.0, 0.0)
                target.angular_velocity = 0.0
                space.remove(*finger_body.shapes)  # type: ignore[union-attr]
                target = None
        if trace and t >= next_frame:
            frames.append(_frame(t, body, first_body, finger_body if target is not None else None))
            next_frame += TRACE_PERIOD
        if step == 0 or step == n_path:
            space.step(DT)  # pymunk's own step after adds and removes: it validates and releases them
        else:
            _CP_STEP(space._space, DT)
        step += 1
        t = step * DT
        if step % 6 == 0 and t > path_time:
            moving = body.velocity.length > 0.01 or abs(body.angular_velocity) > 0.15
            if first_body is not None:
                moving = moving or first_body.velocity.length > 0.01 or abs(first_body.angular_velocity) > 0.15
            if moving:
                still_since = None
            elif still_since is None:
                still_since = t
            elif t - still_since > 0.2:
                settled = True
                break
    if trace:
        frames.append(_frame(t, body, first_body, None))
    pose = _pose(body)
    state, plus_y_up = classify_roll(pose.roll)
    return SectionResult(state=state, plus_y_up=plus_y_up, visible_side=visible_side_for(plus_y_up, handedness),
                         placement=_placement(shoe, pose, box), pose=pose, settled=settled, time=t,
                         first_pose=_pose(first_body) if first_body is not None else None,
                         trace=tuple(frames), box=box, finger_force_n=peak_force)


def _frame(t: float, body: pymunk.Body, first: pymunk.Body | None, finger: pymunk.Body | None) -> TraceFrame:
    return TraceFrame(t, _pose(body), _pose(first) if first is not None else None,
                      None if finger is None else (float(finger.position.x), float(finger.position.y),
                                                   float(finger.angle)))


def _placement(shoe: ShoeModel, pose: SectionPose, box: BoxSection | None) -> str:
    if box is None:
        return "table"
    pts = pose.transform(np.array(shoe.outline))
    tol = 0.004
    inside = (pts[:, 0].min() >= -box.width / 2 - tol and pts[:, 0].max() <= box.width / 2 + tol
              and float(pts[:, 1].min()) < box.height / 2)
    if inside:
        return "in_box"
    com_y = float(pose.transform(np.array([shoe.com]))[0, 0])
    if abs(com_y) > box.width / 2 + box.wall and float(pts[:, 1].min()) < box.height / 2:
        return "fell_off"
    return "on_edge"


# ------------------------------------------------------------------------------ motions in sequence


def _hull_at(shoe: ShoeModel, pose: SectionPose) -> NDArray[np.float64]:
    return pose.transform(np.array(shoe.outline))


def sweeps(shoe: ShoeModel, pose: SectionPose, path: FingerPath, margin: float = 0.003) -> bool:
    """Does the finger capsule come within ``margin`` of the shoe's section anywhere on ``path``?

    A motion that does not leaves the shoe be: :func:`run_motions` skips it, as CellWorld does."""
    hull = _hull_at(shoe, pose)
    t = np.linspace(0.0, path.duration, max(2, int(path.duration / 0.01) + 1))
    y, z, phi = path.at(t)
    up = np.column_stack((-np.sin(phi), np.cos(phi)))
    reach = FINGER_RADIUS + shoe.corner_radius + margin
    for along in (FINGER_RADIUS, FINGER_RADIUS + 0.5 * FINGER_LENGTH, FINGER_RADIUS + FINGER_LENGTH):
        pts = np.column_stack((y, z)) + along * up
        inside = np.ones(len(pts), dtype=bool)
        for i in range(len(hull)):
            a, b = hull[i], hull[(i + 1) % len(hull)]
            e = b - a
            n = np.array([e[1], -e[0]]) / max(float(np.linalg.norm(e)), 1e-12)  # outward (hull is CCW)
            inside &= (pts - a) @ n <= reach
        if inside.any():
            return True
    return False


def settle(shoe: ShoeModel, start: SectionPose, params: SectionParams, **kwargs: object) -> SectionResult:
    """Let a shoe go at ``start`` on the table and see where it comes to rest."""
    return run_episode(shoe, start, params, **kwargs)  # type: ignore[arg-type]


def run_motions(shoe: ShoeModel, start: SectionPose, params: SectionParams, paths: list[FingerPath], *,
                trace: bool = False, handedness: Handedness = Handedness.RIGHT) -> SectionResult:
    """One episode per commanded motion, each from where the last left the shoe (as CellWorld runs a
    skill's motions); the result is the last one's, its trace and time covering them all."""
    result: SectionResult | None = None
    frames: list[TraceFrame] = []
    elapsed = 0.0
    pose = start
    for path in paths:
        if result is not None and not sweeps(shoe, pose, path):
            continue  # as CellWorld: a motion whose finger never reaches the shoe leaves it be
        result = run_episode(shoe, pose, params, finger=path, trace=trace, handedness=handedness)
        frames += [replace(f, t=f.t + elapsed) for f in result.trace]
        elapsed += result.time
        pose = result.pose
    if result is None:
        raise ValueError("run_motions needs at least one path")
    return replace(result, time=elapsed, trace=tuple(frames))
