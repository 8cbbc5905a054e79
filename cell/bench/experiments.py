"""The paper's single reorientation experiments, in the section simulator: one topple, one edge drop.

Two ways to get the finger path an experiment drives the section physics (:mod:`hal.sim.section`) with:

- **planned** (:func:`planned_topple_paths`): the real planner (skills.push.plan_push,
  skills.topple.plan_topple_side / plan_topple_top) plans for the shoe as oracle perception sees it
  lying on the table; each arm motion of the plan is sampled as the simulated arm executes it
  (:func:`hal.sim.devices.sample_trajectory` at its control rate), put through forward kinematics
  and projected into the shoe's section plane by :func:`hal.sim.world.section_finger_path`, the
  projection CellWorld drives every contact with. This is what a packing run commands.
- **section-plane** (:func:`nominal_push_path`, :func:`nominal_rotation_path`, :func:`drop_start`):
  the same motions built directly in the section plane, from the same definitions the planners
  use: the toppling angle and gripper arc of :mod:`domain.toppling`, the motion geometry and
  calibration of :mod:`domain.motions` (through skills.params' PushParams / ToppleParams /
  ContactPlaceParams, which extend them with speed), and the planner's TCP speeds
  (skills.cartesian). No IK, no trajectory: the calibration runs thousands of episodes, and a plan
  costs far more than an episode. tests/cell/bench/test_experiments.py pins that a planned path
  and the section-plane one are the same motion within a few millimetres.

docs/simulator.md ("Calibration") says which experiment goes through which path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from domain.catalogue import ShoeModel, load_box
from domain.motions import SLENDER_SIDE_DEFAULTS, SideRotation, side_defaults
from domain.perceived import PerceivedShoe
from domain.scene import (
    DEFAULT_BOX_CENTER,
    DEFAULT_BOX_YAW,
    DEFAULT_TABLE_Z,
    SHOE_AREA,
    BoxPlacement,
    Handedness,
    SceneSnapshot,
    ShoeInScene,
    ShoePose,
    ShoeState,
    VisibleSide,
    keypoints_in_shoe_frame,
    rotation_x,
    rotation_z,
)
from domain.toppling import gripper_arc, side_toppling_angle, top_toppling_angle
from hal.robot import DEFAULT_TCP_OFFSET, HOME_Q, RobotDescription, default_robot
from hal.sim import section as sec
from hal.sim.world import section_finger_path
from hal.trajectory_sampling import sample_trajectory
from skills.cartesian import CONTACT_TCP_SPEED, DEFAULT_TCP_SPEED
from skills.contact_place import DEFAULT_CONTACT_PLACE
from skills.params import (
    SIDE_TOPPLE,
    SLENDER_SIDE_TOPPLE,
    TOP_TOPPLE,
    PushParams,
    ToppleParams,
)
from skills.plan import MotionPlan
from skills.push import DEFAULT_PUSH

ARM_RATE_HZ = 500.0
"""Control rate the simulated arm samples a trajectory at (hal.sim.devices.SimArm's default)."""


# ------------------------------------------------------------------------------ what is commanded


def commanded_side_rotation(shoe: ShoeModel) -> ToppleParams:
    """The side -> top rotation topple_side commands for ``shoe`` with ``side_topple: auto``
    (domain.motions.side_defaults on the section as it lies on its side: ``height`` across,
    ``width`` up). The paper's experiments use SIDE_TOPPLE, the paper's primitive, for every type."""
    chosen = side_defaults(shoe.height, shoe.width, SideRotation.AUTO)
    return SLENDER_SIDE_TOPPLE if chosen is SLENDER_SIDE_DEFAULTS else SIDE_TOPPLE


def _speeds(speed_scale: float) -> tuple[float, float]:
    """(contact, approach) TCP speeds the planner commands at ``speed_scale`` (skills.cartesian)."""
    return CONTACT_TCP_SPEED * speed_scale, DEFAULT_TCP_SPEED * speed_scale


def _midline_y(shoe: ShoeModel, pose: sec.SectionPose) -> float:
    """Section y of the shoe's toe-heel midline (shoe y = 0), where perception puts its position."""
    return float(pose.transform(np.array([[0.0, 0.0]]))[0, 0])


def _extent(shoe: ShoeModel, pose: sec.SectionPose) -> tuple[float, float]:
    """(across, up) of the section as it lies: what perception reports as width and height."""
    hull = pose.transform(np.array(shoe.outline))
    return float(np.ptp(hull[:, 0])), float(np.ptp(hull[:, 1]))


def _timed(points: list[tuple[float, float, float, float]]) -> sec.FingerPath:
    """(y, z, phi, speed to the next point) waypoints -> a FingerPath (rotation at most 2 rad/s)."""
    w = np.array([p[:3] for p in points], dtype=float)
    speed = np.array([p[3] for p in points[:-1]], dtype=float)
    seg = np.maximum(np.linalg.norm(np.diff(w[:, :2], axis=0), axis=1) / speed, np.abs(np.diff(w[:, 2])) / 2.0)
    seg = np.maximum(seg, 1e-3)
    t = np.concatenate(([0.0], np.cumsum(seg)))
    return sec.FingerPath(t, w[:, 0], w[:, 1], w[:, 2])


# ------------------------------------------------------------------------------ section-plane paths


def nominal_push_path(shoe: ShoeModel, pose: sec.SectionPose, direction: int, motion: PushParams = DEFAULT_PUSH,
                      *, offset: float = 0.0) -> list[sec.FingerPath]:
    """skills.push in the section: a vertical fingertip comes down beside the sole-up shoe, sweeps across
    it towards ``direction`` (+1/-1) to ``push_past_midline`` beyond its midline, then rises: three
    motions (descend, push, retreat), each its own episode as CellWorld runs them. ``offset``:
    placement error (y)."""
    d = 1.0 if direction > 0 else -1.0
    across, up = _extent(shoe, pose)
    contact, approach = _speeds(motion.speed_scale)
    mid = _midline_y(shoe, pose) + offset
    z = motion.push_height(up)
    y0 = mid - d * (across / 2 + motion.clearance)
    y1 = mid + d * motion.push_past_midline
    return [_timed([(y0, z + motion.approach_height, 0.0, approach), (y0, z, 0.0, 0.0)]),
            _timed([(y0, z, 0.0, contact), (y1, z, 0.0, 0.0)]),
            _timed([(y1, z, 0.0, approach), (y1, z + motion.retreat_height, 0.0, 0.0)])]


def nominal_rotation_path(shoe: ShoeModel, pose: sec.SectionPose, direction: int, motion: ToppleParams, *,
                          offset: float = 0.0) -> list[sec.FingerPath]:
    """skills.topple in the section: the rotation action with gripper interference (Algorithm 1, eqs. 9-12s).

    From the side the shoe tips towards ``direction`` about the edge where its sole plane meets the
    table (the contact is above that edge at the shoe's top); from the top state about the section's
    edge towards ``direction`` (the contact is above the midline). The fingertip goes onto the contact
    point (tilted, along its tool axis), turns about the flange on :func:`domain.toppling.gripper_arc`,
    then rises: three motions (onto the contact, the arc, the retreat), each its own episode as
    CellWorld runs them. ``motion``'s calibration fields must be set (SIDE_TOPPLE, TOP_TOPPLE, ...);
    ``offset`` shifts the whole path along y (placement error). Raises ValueError for unset fields.
    """
    d = 1.0 if direction > 0 else -1.0
    state, _ = sec.classify_roll(pose.roll)
    across, up = _extent(shoe, pose)
    inset, press, overshoot = motion.calibration()
    length = motion.gripper_length if motion.gripper_length is not None else DEFAULT_TCP_OFFSET
    if state is ShoeState.SIDE:
        edge_y = float(pose.y)  # where the sole plane (shoe z = 0) meets the table
        contact = np.array([-inset, up - press])
        theta = side_toppling_angle(shoe.width, shoe.height)
    else:
        edge_y = _midline_y(shoe, pose) + d * across / 2
        contact = np.array([-across / 2 - inset, up - press])
        theta = top_toppling_angle(shoe.width, shoe.height)
    edge_y += offset
    arc = gripper_arc(contact, theta * (1.0 + overshoot), length)
    n = max(8, math.ceil((arc.phi_end - arc.phi_start) / 0.02))
    contact_speed, approach_speed = _speeds(motion.speed_scale)

    def section(phi: float) -> tuple[float, float, float]:
        # Tool axis (flange -> tip) is (d cos phi, sin phi) in (y, z); FingerPath's phi has axis (sin, -cos).
        u, v = arc.fingertip(phi)
        return edge_y + d * float(u), float(v), math.atan2(d * math.cos(phi), -math.sin(phi))

    points = [section(p) for p in np.linspace(arc.phi_start, arc.phi_end, n + 1)]
    y0, z0, a0 = points[0]
    approach = (y0 - motion.approach_distance * math.sin(a0), z0 + motion.approach_distance * math.cos(a0), a0)
    y1, z1, a1 = points[-1]
    return [_timed([(*approach, approach_speed), (*points[0], 0.0)]),
            _timed([(*p, contact_speed) for p in points[:-1]] + [(*points[-1], 0.0)]),
            _timed([(y1, z1, a1, approach_speed), (y1, z1 + motion.retreat_height, a1, 0.0)])]


def topple(shoe: ShoeModel, from_state: ShoeState, params: sec.SectionParams, *, direction: int = 1,
           plus_y_up: bool = True, offset: float = 0.0, trace: bool = False,
           handedness: Handedness = Handedness.RIGHT, push: PushParams = DEFAULT_PUSH,
           side: ToppleParams = SIDE_TOPPLE, top: ToppleParams = TOP_TOPPLE) -> sec.SectionResult:
    """The toppling primitive the planners command for ``from_state`` (push from bottom, rotation
    otherwise), on its section-plane path, from the shoe's resting pose.

    From the side state the tip goes towards the sole: ``direction`` +1 with ``plus_y_up`` (the sole
    then lies towards +y), -1 otherwise.
    """
    pose = sec.resting_pose(shoe, from_state, plus_y_up)
    if from_state is ShoeState.BOTTOM:
        paths = nominal_push_path(shoe, pose, direction, push, offset=offset)
    else:
        paths = nominal_rotation_path(shoe, pose, direction, side if from_state is ShoeState.SIDE else top,
                                      offset=offset)
    return sec.run_motions(shoe, pose, params, paths, trace=trace, handedness=handedness)


def drop_start(shoe: ShoeModel, box: sec.BoxSection, offset: float,
               rim_gap: float = DEFAULT_CONTACT_PLACE.rim_gap) -> sec.SectionPose:
    """skills.contact_place in the section: a top-state shoe held ``rim_gap`` over the rim of wall C,
    its midline (where the gripper holds it) ``offset`` inside the wall's inner face."""
    pose = sec.rest_pose(shoe, ShoeState.TOP, floor_z=box.height + rim_gap)
    return sec.SectionPose(pose.y - _midline_y(shoe, pose) - box.width / 2 + offset, pose.z, pose.roll)


def trisection_y(box: sec.BoxSection, near_b: bool) -> float:
    """Section y of the trisection point of P_B P_C (skills.geometry.trisection): wall B at +width/2."""
    return box.width / 6 if near_b else -box.width / 6


def first_shoe_pose(shoe: ShoeModel, box: sec.BoxSection) -> sec.SectionPose:
    """skills.place.plan_place_first: side state, Z = -Y_box, its perceived position (the
    toe-heel midpoint, domain.scene keypoints) over the trisection point near P_B; lowered to the floor."""
    pose = sec.resting_pose(shoe, ShoeState.SIDE, plus_y_up=True)
    mid = keypoints_in_shoe_frame(shoe.size, Handedness.RIGHT)[:2].mean(axis=0)  # toe, heel
    at = float(pose.transform(np.array([[mid[1], mid[2]]]))[0, 0])
    return sec.SectionPose(pose.y + trisection_y(box, True) - at, pose.z, pose.roll)


def drop(shoe: ShoeModel, box: sec.BoxSection, offset: float, params: sec.SectionParams, *, second: bool = False,
         trace: bool = False, handedness: Handedness = Handedness.RIGHT,
         first: sec.SectionPose | None = None) -> sec.SectionResult:
    """Contact reorientation: release a top-state shoe over the rim of wall C at ``offset`` (m) inwards.

    ``second``: a first shoe lies in the box (at ``first``, default :func:`first_shoe_pose`).
    """
    if second and first is None:
        first = first_shoe_pose(shoe, box)
    return sec.run_episode(shoe, drop_start(shoe, box, offset), params, box=box, first=first if second else None,
                           trace=trace, handedness=handedness)


def drop_succeeded(result: sec.SectionResult) -> bool:
    """Contact reorientation worked: in the box, side state, Z pointing away from wall C (towards B)."""
    return result.placement == "in_box" and result.state is ShoeState.SIDE and result.z_axis[0] > 0.7


# ------------------------------------------------------------------------------ planned paths


@dataclass(frozen=True)
class PlannedExperiment:
    """A real planner's plan for one shoe lying on the table, and its motions in the shoe's section.

    ``start`` is the shoe's section pose (y along ``u``, the section's horizontal axis in the world);
    ``paths`` one FingerPath per arm motion of ``plan``, in the same coordinates.
    """

    plan: MotionPlan
    start: sec.SectionPose
    paths: tuple[sec.FingerPath, ...]
    u: NDArray[np.float64]


def _lying_shoe(shoe: ShoeModel, state: ShoeState, plus_y_up: bool, handedness: Handedness,
                ) -> tuple[ShoeInScene, sec.SectionPose]:
    """The shoe at the middle of the table area, X along world x (section y = world y), at rest.

    As CellWorld puts a shoe down: from its resting pose, settled by the nominal physics, so the
    planner perceives and the trials start from where the physics leaves a shoe lying in ``state``.
    """
    rest = sec.settle(shoe, sec.resting_pose(shoe, state, plus_y_up), sec.nominal_params(shoe), max_time=2.0).pose
    x = 0.5 * sum(SHOE_AREA[0])
    y = 0.5 * sum(SHOE_AREA[1])
    rotation = rotation_z(0.0) @ rotation_x(rest.roll)
    position = np.array([x, y + rest.y, DEFAULT_TABLE_Z + rest.z])
    state_now, plus_y = sec.classify_roll(rest.roll)
    truth = ShoeInScene(name="right" if handedness is Handedness.RIGHT else "left", handedness=handedness,
                        shoe_type=shoe.name, size=shoe.size, pose=ShoePose.from_matrix(position, rotation),
                        state=state_now, visible_side=sec.visible_side_for(plus_y, handedness))
    return truth, sec.SectionPose(float(position[1]), rest.z, rest.roll)


def plan_section_paths(plan: MotionPlan, u: NDArray[np.float64], robot: RobotDescription | None = None,
                       table_z: float = DEFAULT_TABLE_Z) -> tuple[sec.FingerPath, ...]:
    """Every arm motion of ``plan`` as the simulated arm executes it, projected into the section plane
    whose horizontal axis is ``u`` (world): the finger paths CellWorld would drive the physics with."""
    robot = robot if robot is not None else default_robot()
    data = robot.create_data()
    out = []
    for motion in plan.motions:
        traj = motion.trajectory
        cycle = 1.0 / ARM_RATE_HZ
        n = max(1, math.ceil(traj.duration / cycle - 1e-9))
        t = np.minimum(np.arange(n + 1) * cycle, traj.duration)
        q, _ = sample_trajectory(traj, t)
        poses = np.array([robot.tcp_pose(qi, data) for qi in q])
        out.append(section_finger_path(t, poses, u, table_z))
    return tuple(out)


def planned_topple(shoe: ShoeModel, from_state: ShoeState, *, direction: int = 1, plus_y_up: bool = True,
                   handedness: Handedness = Handedness.RIGHT, push: PushParams = DEFAULT_PUSH,
                   side: ToppleParams = SIDE_TOPPLE, top: ToppleParams = TOP_TOPPLE,
                   robot: RobotDescription | None = None) -> PlannedExperiment:
    """The real planner's toppling plan for ``shoe`` lying in ``from_state`` (oracle perception, arm at
    home), towards section ``direction`` (+1 = world +y), with its motions projected into the section.

    Raises ValueError when no face of the shoe lies towards ``direction`` for a push or top topple,
    and the planner's SkillPlanningError when it refuses.
    """
    from perception.oracle import oracle_perception
    from skills.geometry import face_direction
    from skills.plan import SkillContext
    from skills.push import plan_push
    from skills.topple import plan_topple_side, plan_topple_top

    robot = robot if robot is not None else default_robot()
    truth, start = _lying_shoe(shoe, from_state, plus_y_up, handedness)
    box = load_box(shoe.default_box)
    placement = BoxPlacement(DEFAULT_BOX_CENTER, DEFAULT_BOX_YAW, box.size, box.wall)
    snapshot = SceneSnapshot(DEFAULT_TABLE_Z, placement, box.name, (truth,))
    ctx = SkillContext(oracle_perception(snapshot), np.array(HOME_Q), robot, DEFAULT_TABLE_Z)
    perceived: PerceivedShoe = ctx.perception.shoes[0]
    u = np.array([0.0, 1.0, 0.0])
    d = 1.0 if direction > 0 else -1.0
    if from_state is ShoeState.SIDE:
        plan = plan_topple_side(ctx, perceived, d * u, side)
    else:
        want = next((w for w in VisibleSide if float(face_direction(perceived, w.opposite()) @ u) * d > 0), None)
        if want is None:
            raise ValueError(f"no face of the shoe lies towards section direction {direction}")
        plan = plan_push(ctx, perceived, want, push) if from_state is ShoeState.BOTTOM else \
            plan_topple_top(ctx, perceived, want, top)
    return PlannedExperiment(plan, start, plan_section_paths(plan, u, robot), u)


@lru_cache(maxsize=64)
def planned_topple_paths(shoe: ShoeModel, from_state: ShoeState, side: ToppleParams = SIDE_TOPPLE,
                         ) -> tuple[sec.SectionPose, tuple[sec.FingerPath, ...]]:
    """The planned toppling of ``shoe`` from ``from_state`` towards +y (the sole, from the side), as
    (start pose, finger paths from the first motion that reaches the shoe): the arm's approach from
    home never touches it, and leaving it out spares the physics seconds of simulated free motion.

    Planned once per shoe, state and rotation (cached): the trials of a calibration cell differ only
    in physics and placement error. Raises ValueError if no planned motion reaches the shoe.
    """
    planned = planned_topple(shoe, from_state, side=side)
    paths = planned.paths
    first = next((i for i, path in enumerate(paths) if sec.sweeps(shoe, planned.start, path)), None)
    if first is None:
        raise ValueError(f"no motion of the planned {planned.plan.skill} reaches the {shoe.name} shoe")
    return planned.start, paths[first:]


def planned_topple_episode(shoe: ShoeModel, from_state: ShoeState, params: sec.SectionParams, *,
                           offset: float = 0.0, side: ToppleParams = SIDE_TOPPLE, trace: bool = False,
                           handedness: Handedness = Handedness.RIGHT) -> sec.SectionResult:
    """One toppling trial on the planner's path: the physics of ``params``, the path shifted by
    ``offset`` along the section's y (the placement error of arm and perception, as CellWorld adds it)."""
    start, paths = planned_topple_paths(shoe, from_state, side)
    shifted = [replace(path, y=path.y + offset) for path in paths]
    return sec.run_motions(shoe, start, params, shifted, trace=trace, handedness=handedness)
