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

from domain.catalogue import BoxModel, ShoeModel
from domain.scene import Handedness, ShoeState, VisibleSide, keypoints_in_shoe_frame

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
DEFAULT_L_GRIPPER = 0.20
"""Rotation radius L_gripper of eqs 9-12s: flange to fingertip, the TCP offset skills/ uses (m)."""
TABLE_ELASTICITY = 1.0
"""Restitution factor of the table and the box floor: 1.0 = the shoe file's restitution is the one against
them (0.5 halved it and left no bounce in a contact drop, the paper's sports/leather failure)."""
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
    sports shoe's tapering upper: 96 deg on its side) rests at that tilt, as the settled physics and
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

    def limit(self, target: pymunk.Body, finger: pymunk.Body) -> None:
        stretch = (target.position - finger.position).length
        self.spring.stiffness = self.stiffness if stretch * self.stiffness <= self.force else self.force / stretch


def _raw_step() -> Callable[[Any, float], None] | None:
    """The bare chipmunk step, or None if pymunk's internals are not where 7.4 keeps them. pymunk's
    ``Space.step`` adds Python bookkeeping for callbacks and deferred adds/removes that an episode
    never uses (a third of its time). Call it as ``raw(space._space, dt)`` and never keep the
    handle: an extra reference lets the space's shapes be freed before the space (a crash in
    pymunk's space destructor)."""
    try:
        from pymunk._chipmunk import lib
    except ImportError:
        return None
    return getattr(lib, "cpSpaceStep", None)


_CP_STEP = _raw_step()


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
    raw_step = _CP_STEP if hasattr(space, "_space") else None
    target = finger_body = spring = None
    if finger is not None:
        target, finger_body, spring = _finger(space, finger, params)

    path_time = finger.duration if finger is not None else 0.0
    n_path = int(math.ceil(path_time / DT))
    velocities: list[tuple[float, float, float]] = []
    if finger is not None:
        # The kinematic target integrates its velocity exactly, so the velocities that carry it from
        # sample to sample are known in advance; pymunk is told only when they change (they are
        # piecewise constant along straight moves): attribute writes are the loop's Python cost.
        ys, zs, phis = finger.at(np.arange(0, n_path + 1) * DT)
        vy, vz, w = (np.round(np.diff(a) / DT, 9) for a in (ys, zs, phis))
        velocities = list(zip(vy.tolist(), vz.tolist(), w.tolist(), strict=True))
    last_velocity: tuple[float, float, float] | None = None
    frames: list[TraceFrame] = []
    next_frame = 0.0
    still_since: float | None = None
    step, t = 0, 0.0
    end = path_time + max_time
    settled = False
    while t < end:
        if target is not None:
            if step < n_path:
                v = velocities[step]
                if v != last_velocity:
                    target.velocity = (v[0], v[1])
                    target.angular_velocity = v[2]
                    last_velocity = v
                if step % _EVERY == 0:
                    spring.limit(target, finger_body)  # type: ignore[union-attr, arg-type]
            elif step == n_path:  # path done: the gripper leaves the section
                target.velocity = (0.0, 0.0)
                target.angular_velocity = 0.0
                space.remove(*finger_body.shapes)  # type: ignore[union-attr]
                target = None
        if trace and t >= next_frame:
            frames.append(_frame(t, body, first_body, finger_body if target is not None else None))
            next_frame += TRACE_PERIOD
        if raw_step is None or step == 0 or step == n_path:
            space.step(DT)  # pymunk's own step after adds and removes: it validates and releases them
        else:
            raw_step(space._space, DT)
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
                         trace=tuple(frames), box=box)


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


# ------------------------------------------------------------------------------- nominal motions
# The section projections of the TCP paths skills/ commands (skills/push.py, skills/topple.py with
# skills/toppling.gripper_arc, skills/contact_place.py, skills/place.py), with their default
# parameters (skills/params.py). scripts/calibrate_sim.py checks the arc against skills' own code.


@dataclass(frozen=True)
class PushMotion:
    """skills.params.PushParams: the vertical fingertip starts ``clearance`` beside the shoe's face at
    ``height_fraction`` of its height (at least 2 cm), sweeps to ``past_midline`` beyond the midline."""

    clearance: float = 0.035
    height_fraction: float = 0.85
    past_midline: float = 0.02
    approach_height: float = 0.08
    retreat_height: float = 0.08
    speed: float = 0.10


@dataclass(frozen=True)
class RotationMotion:
    """skills.params.ToppleParams for the rotation action: contact point ``contact_inset`` from the
    paper's (above the toppling edge from the side, the midline from the top) towards the shoe body,
    ``press_depth`` into its top surface; the shoe is to turn by theta (1 + ``overshoot``) while the
    tool turns about its flange at ``gripper_length`` (the TCP offset) from the fingertip."""

    contact_inset: float
    press_depth: float
    overshoot: float
    gripper_length: float = 0.20
    approach_distance: float = 0.06
    retreat_height: float = 0.08
    speed: float = 0.10


SIDE_ROTATION = RotationMotion(contact_inset=0.025, press_depth=0.005, overshoot=0.3)
"""skills.params.SIDE_TOPPLE (side -> top)."""
SLENDER_SIDE_ROTATION = RotationMotion(contact_inset=0.08, press_depth=0.02, overshoot=1.2)
"""skills.params.SLENDER_SIDE_TOPPLE: what skills/ commands side -> top for a slender section (high heel)."""
SLENDER_ASPECT = 1.4
"""skills.params.SLENDER_ASPECT: side-state across / up from which skills/ uses SLENDER_SIDE_ROTATION."""
TOP_ROTATION = RotationMotion(contact_inset=0.015, press_depth=0.005, overshoot=0.6)
"""skills.params.TOP_TOPPLE (top -> side)."""
APPROACH_SPEED = 0.25
"""Straight approach and retreat moves (skills.cartesian.DEFAULT_TCP_SPEED x speed scale 0.5), m/s."""
RIM_GAP = 0.004
"""skills.params.ContactPlaceParams.rim_gap: the held shoe's lowest point above the rim at release."""
RELEASE_GAP = 0.01
"""skills.params.PickPlaceParams.release_gap: a placed shoe's lowest point above the box floor at release."""


def commanded_side_rotation(shoe: ShoeModel) -> RotationMotion:
    """The side -> top rotation skills/ commands for ``shoe`` (skills.topple.side_defaults): lying on its
    side the section is ``height`` across and ``width`` up; a slender one gets SLENDER_SIDE_ROTATION.
    The paper's experiments (hal.sim.calibration) use SIDE_ROTATION, the paper's primitive, for all."""
    return SLENDER_SIDE_ROTATION if shoe.height >= SLENDER_ASPECT * shoe.width else SIDE_ROTATION


def _hull_at(shoe: ShoeModel, pose: SectionPose) -> NDArray[np.float64]:
    return pose.transform(np.array(shoe.outline))


def _rotate(p: NDArray[np.float64], centre: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    d = p - centre
    return centre + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def toppling_angle(shoe: ShoeModel, state: ShoeState) -> float:
    """theta of Algorithm 1: atan(H/W) from the side state, atan(W/H) from the top state (W, H of the shoe)."""
    w, h = shoe.width, shoe.height
    return math.atan2(h, w) if state is ShoeState.SIDE else math.atan2(w, h)


def rotation_angles(shoe: ShoeModel, state: ShoeState, l_gripper: float = DEFAULT_L_GRIPPER,
                    ) -> tuple[float, float, float, float]:
    """(theta, alpha, beta, beta_max) of eqs 9-12s for the rotation action from ``state`` (side or top)."""
    w, h = shoe.width, shoe.height
    theta = toppling_angle(shoe, state)
    if state is ShoeState.SIDE:
        alpha = 2 * math.asin(min(1.0, w * math.sin(theta / 2) / l_gripper))
        beta = alpha / 2 + theta / 2
        beta_max = math.acos(max(-1.0, (l_gripper - w) / l_gripper))
    else:
        r = math.hypot(w / 2, h)
        alpha = 2 * math.asin(min(1.0, r * math.sin(theta / 2) / l_gripper))
        beta = alpha / 2 + theta / 2 - math.atan2(w / 2, h)
        beta_max = math.acos(max(-1.0, (l_gripper - h) / l_gripper))
    return theta, alpha, beta, beta_max


def _midline_y(shoe: ShoeModel, pose: SectionPose) -> float:
    """Section y of the shoe's toe-heel midline (shoe y = 0), where perception puts its position."""
    return float(pose.transform(np.array([[0.0, 0.0]]))[0, 0])


def nominal_push_path(shoe: ShoeModel, pose: SectionPose, direction: int, motion: PushMotion = PushMotion(), *,
                      offset: float = 0.0) -> list[FingerPath]:
    """skills.push: a vertical fingertip comes down beside the sole-up shoe, sweeps across it towards
    ``direction`` (+1/-1) to ``past_midline`` beyond its midline, then rises: three motions (descend,
    push, retreat), each its own episode as CellWorld runs them. ``offset``: placement error (y)."""
    d = 1.0 if direction > 0 else -1.0
    hull = _hull_at(shoe, pose)
    across = float(np.ptp(hull[:, 0]))
    up = float(np.ptp(hull[:, 1]))
    mid = _midline_y(shoe, pose) + offset
    z = max(0.02, motion.height_fraction * up)
    y0 = mid - d * (across / 2 + motion.clearance)
    y1 = mid + d * motion.past_midline
    return [_timed([(y0, z + motion.approach_height, 0.0, APPROACH_SPEED), (y0, z, 0.0, 0.0)]),
            _timed([(y0, z, 0.0, motion.speed), (y1, z, 0.0, 0.0)]),
            _timed([(y1, z, 0.0, APPROACH_SPEED), (y1, z + motion.retreat_height, 0.0, 0.0)])]


def gripper_arc(contact: NDArray[np.float64], theta: float, length: float) -> tuple[NDArray[np.float64], float, float]:
    """domain.toppling.gripper_arc in (u, v) (u along the toppling direction, origin at the edge):
    (flange centre, phi_start, phi_end) of a fingertip that starts on ``contact`` and ends on it turned
    clockwise by theta about the edge; the centre lies above the chord (the arcs share their chord)."""
    p0 = np.asarray(contact, dtype=float)
    p1 = _rotate(p0, np.zeros(2), -theta)
    chord = p1 - p0
    half = float(np.linalg.norm(chord)) / 2.0
    if half > length:
        raise ValueError("the chord is longer than the gripper's diameter of rotation")
    n = np.array([-chord[1], chord[0]]) / (2.0 * half)
    if n[1] < 0:
        n = -n
    centre = (p0 + p1) / 2.0 + n * math.sqrt(length ** 2 - half ** 2)
    phi0 = math.atan2(p0[1] - centre[1], p0[0] - centre[0])
    phi1 = math.atan2(p1[1] - centre[1], p1[0] - centre[0])
    if phi1 < phi0:
        phi1 += 2 * math.pi
    return centre, phi0, phi1


def nominal_rotation_path(shoe: ShoeModel, pose: SectionPose, direction: int, motion: RotationMotion, *,
                          offset: float = 0.0) -> list[FingerPath]:
    """skills.topple: the rotation action with gripper interference (Algorithm 1, eqs 9-12s).

    From the side the shoe tips towards ``direction`` about the edge where its sole plane meets the
    table (the contact is above that edge at the shoe's top, from the top state about the section's
    edge towards ``direction`` (the contact is above the midline). The fingertip goes onto the contact
    point (tilted, along its tool axis), turns about the flange on :func:`gripper_arc`, then rises:
    three motions (onto the contact, the arc, the retreat), each its own episode as CellWorld runs
    them (the arm stops between motions). ``offset`` shifts the whole path along y (placement error).
    """
    d = 1.0 if direction > 0 else -1.0
    state, _ = classify_roll(pose.roll)
    hull = _hull_at(shoe, pose)
    up = float(np.ptp(hull[:, 1]))
    across = float(np.ptp(hull[:, 0]))
    if state is ShoeState.SIDE:
        edge_y = float(pose.y)  # where the sole plane (shoe z = 0) meets the table
        contact = np.array([-motion.contact_inset, up - motion.press_depth])
    else:
        edge_y = _midline_y(shoe, pose) + d * across / 2
        contact = np.array([-across / 2 - motion.contact_inset, up - motion.press_depth])
    edge_y += offset
    theta = toppling_angle(shoe, state) * (1.0 + motion.overshoot)
    centre, phi0, phi1 = gripper_arc(contact, theta, motion.gripper_length)
    n = max(8, int(math.ceil((phi1 - phi0) / 0.02)))

    def section(u: float, v: float, phi: float) -> tuple[float, float, float]:
        # Tool axis (flange -> tip) is (d cos phi, sin phi) in (y, z); FingerPath's phi has axis (sin, -cos).
        return edge_y + d * u, v, math.atan2(d * math.cos(phi), -math.sin(phi))

    arc = [section(*(centre + motion.gripper_length * np.array([math.cos(p), math.sin(p)])), p)
           for p in np.linspace(phi0, phi1, n + 1)]
    y0, z0, a0 = arc[0]
    approach = (y0 - motion.approach_distance * math.sin(a0), z0 + motion.approach_distance * math.cos(a0), a0)
    y1, z1, a1 = arc[-1]
    return [_timed([(*approach, APPROACH_SPEED), (*arc[0], 0.0)]),
            _timed([(*p, motion.speed) for p in arc[:-1]] + [(*arc[-1], 0.0)]),
            _timed([(y1, z1, a1, APPROACH_SPEED), (y1, z1 + motion.retreat_height, a1, 0.0)])]


def _sweeps(shoe: ShoeModel, pose: SectionPose, path: FingerPath, margin: float = 0.003) -> bool:
    """Does the finger capsule come within ``margin`` of the shoe's section anywhere on ``path``?"""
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


def _timed(points: list[tuple[float, float, float, float]]) -> FingerPath:
    """(y, z, phi, speed to the next point) waypoints -> a FingerPath (rotation at most 2 rad/s)."""
    w = np.array([p[:3] for p in points], dtype=float)
    speed = np.array([p[3] for p in points[:-1]], dtype=float)
    seg = np.maximum(np.linalg.norm(np.diff(w[:, :2], axis=0), axis=1) / speed, np.abs(np.diff(w[:, 2])) / 2.0)
    seg = np.maximum(seg, 1e-3)
    t = np.concatenate(([0.0], np.cumsum(seg)))
    return FingerPath(t, w[:, 0], w[:, 1], w[:, 2])


# ------------------------------------------------------------------------------ episode shortcuts


def settle(shoe: ShoeModel, start: SectionPose, params: SectionParams, **kwargs: object) -> SectionResult:
    """Let a shoe go at ``start`` on the table and see where it comes to rest."""
    return run_episode(shoe, start, params, **kwargs)  # type: ignore[arg-type]


def topple(shoe: ShoeModel, from_state: ShoeState, params: SectionParams, *, direction: int = 1,
           plus_y_up: bool = True, offset: float = 0.0, trace: bool = False,
           handedness: Handedness = Handedness.RIGHT, push: PushMotion = PushMotion(),
           side: RotationMotion = SIDE_ROTATION, top: RotationMotion = TOP_ROTATION) -> SectionResult:
    """The toppling primitive skills/ plans for ``from_state`` (push from bottom, rotation otherwise).

    From the side state the tip goes towards the sole: ``direction`` +1 with ``plus_y_up`` (the sole
    then lies towards +y), -1 otherwise.
    """
    pose = resting_pose(shoe, from_state, plus_y_up)
    if from_state is ShoeState.BOTTOM:
        paths = nominal_push_path(shoe, pose, direction, push, offset=offset)
    else:
        paths = nominal_rotation_path(shoe, pose, direction, side if from_state is ShoeState.SIDE else top,
                                      offset=offset)
    return run_motions(shoe, pose, params, paths, trace=trace, handedness=handedness)


def run_motions(shoe: ShoeModel, start: SectionPose, params: SectionParams, paths: list[FingerPath], *,
                trace: bool = False, handedness: Handedness = Handedness.RIGHT) -> SectionResult:
    """One episode per commanded motion, each from where the last left the shoe (as CellWorld runs a
    skill's motions); the result is the last one's, its trace and time covering them all."""
    result: SectionResult | None = None
    frames: list[TraceFrame] = []
    elapsed = 0.0
    pose = start
    for k, path in enumerate(paths):
        if result is not None and not _sweeps(shoe, pose, path):
            continue  # as CellWorld: a motion whose finger never reaches the shoe leaves it be
        result = run_episode(shoe, pose, params, finger=path, trace=trace, handedness=handedness)
        frames += [replace(f, t=f.t + elapsed) for f in result.trace]
        elapsed += result.time
        pose = result.pose
    if result is None:
        raise ValueError("run_motions needs at least one path")
    return replace(result, time=elapsed, trace=tuple(frames))


def drop_start(shoe: ShoeModel, box: BoxSection, offset: float, rim_gap: float = RIM_GAP) -> SectionPose:
    """skills.contact_place: a top-state shoe held ``rim_gap`` over the rim of wall C, its midline
    (where the gripper holds it) ``offset`` inside the wall's inner face."""
    pose = rest_pose(shoe, ShoeState.TOP, floor_z=box.height + rim_gap)
    return SectionPose(pose.y - _midline_y(shoe, pose) - box.width / 2 + offset, pose.z, pose.roll)


def trisection_y(box: BoxSection, near_b: bool) -> float:
    """Section y of the trisection point of P_B P_C (skills.geometry.trisection): wall B at +width/2."""
    return box.width / 6 if near_b else -box.width / 6


def first_shoe_pose(shoe: ShoeModel, box: BoxSection) -> SectionPose:
    """skills.place.plan_pick_and_place_first: side state, Z = -Y_box, its perceived position (the
    toe-heel midpoint, domain.scene keypoints) over the trisection point near P_B; lowered to the floor."""
    pose = resting_pose(shoe, ShoeState.SIDE, plus_y_up=True)
    mid = keypoints_in_shoe_frame(shoe.size, Handedness.RIGHT)[:2].mean(axis=0)  # toe, heel
    at = float(pose.transform(np.array([[mid[1], mid[2]]]))[0, 0])
    return SectionPose(pose.y + trisection_y(box, True) - at, pose.z, pose.roll)


def drop(shoe: ShoeModel, box: BoxSection, offset: float, params: SectionParams, *, second: bool = False,
         trace: bool = False, handedness: Handedness = Handedness.RIGHT,
         first: SectionPose | None = None) -> SectionResult:
    """Contact reorientation: release a top-state shoe over the rim of wall C at ``offset`` (m) inwards.

    ``second``: a first shoe lies in the box (at ``first``, default :func:`first_shoe_pose`).
    """
    if second and first is None:
        first = first_shoe_pose(shoe, box)
    return run_episode(shoe, drop_start(shoe, box, offset), params, box=box, first=first if second else None,
                       trace=trace, handedness=handedness)


def drop_succeeded(result: SectionResult) -> bool:
    """Contact reorientation worked: in the box, side state, Z pointing away from wall C (towards B)."""
    return (result.placement == "in_box" and result.state is ShoeState.SIDE and result.z_axis[0] > 0.7)
