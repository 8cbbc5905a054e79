"""The simulated cell: table, box, a left and a right shoe, and what the arm and gripper do to them.

:class:`CellWorld` implements :class:`hal.sim.hooks.WorldHooks`. The simulated devices report each
executed motion and gripper command; the world turns them into shoe motion by physics only:

- closing the gripper with the TCP over a shoe (within ``GRASP_XY`` of its footprint centre and
  near its top surface) attaches it; the soft gripper grasps from above, so the shoe keeps its roll
  and follows the TCP rigidly (yaw follows the TCP's);
- opening it drops the shoe: over the table the section physics settles it (an unstable state
  rolls), over or inside the box the drop runs with the box walls and a shoe already in the box as
  obstacles;
- a motion with nothing held whose finger capsule sweeps a shoe runs the section physics on the
  actual commanded TCP path, projected into the plane perpendicular to the shoe's X axis through
  its midpoint.

Sections of the catalogue are left-right symmetric, so a shoe lying antiparallel in the same plane
(the first shoe in the box) is represented by its Z axis alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from domain.catalogue import BoxModel, ShoeModel
from domain.scene import (
    COMBINATIONS,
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
    classify_rotation,
    rotation_x,
    rotation_z,
    state_roll,
)
from hal.robot import HOME_Q, RobotDescription, default_robot
from hal.sim import plan_contact as pc
from hal.sim import section as sec

if TYPE_CHECKING:
    from hal.sim.render import Overlay
    from hal.sim.render import Renderer as SceneRenderer

Renderer = Callable[[SceneSnapshot], tuple[NDArray[np.uint8], NDArray[np.uint16]]]


class FlangeAttachment(Protocol):
    """Something the simulated arm carries on its flange that the camera sees (hal.sim.board's calibration board)."""

    def placed(self, world_T_tcp: NDArray[np.float64]) -> Overlay:
        """What the camera draws with the TCP at ``world_T_tcp`` (4x4, base frame)."""
        ...

GRASP_XY = 0.04
"""How far (m, in xy) the TCP may be from a shoe's footprint centre for a grasp to take hold."""
GRASP_Z_BELOW, GRASP_Z_ABOVE = 0.05, 0.02
"""The TCP must be between top-surface - below and top-surface + above (m) to grasp."""
RELEASE_JITTER = 0.002
"""Sd (m) of how the soft fingers shift a shoe sideways as they open."""
FAULTS = ("slip", "topple_overshoot", "topple_stuck", "contact_wrong", "empty_grasp")
SWEEP_FAULTS = frozenset({"topple_overshoot", "topple_stuck"})
"""Faults that perturb a topple or push: armed, they act from the skill's first contact with a shoe to its end
(the next close of the fingers), since one topple touches the shoe in several motions."""
STUCK_FORCE = 0.1
"""topple_stuck: the share of the finger's sampled force the section physics gets (too little to tip a shoe)."""
GRAVITY = 9.81
END_WALL_TOLERANCE = 0.005
"""How far (m) a released shoe may reach past an end wall of the box (the soft upper gives) before it rests on it."""


@dataclass
class _Shoe:
    name: str
    handedness: Handedness
    rotation: NDArray[np.float64]
    position: NDArray[np.float64]
    in_box: bool = False
    held: bool = False


class CellWorld:
    """Ground truth of the simulated cell, moved only by physics of what the devices executed."""

    def __init__(self, shoe: ShoeModel, box: BoxModel, robot: RobotDescription | None = None, seed: int = 0,
                 renderer: Renderer | None = None) -> None:
        self.shoe_model = shoe
        self.box_model = box
        self.robot = robot if robot is not None else default_robot()
        self._data = self.robot.create_data()
        self.table_z = DEFAULT_TABLE_Z
        self.box = BoxPlacement(DEFAULT_BOX_CENTER, DEFAULT_BOX_YAW, box.size, box.wall)
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._renderer = renderer
        self._scene_renderer: SceneRenderer | None = None
        self.flange_attachment: FlangeAttachment | None = None
        """Drawn by the camera where the arm carries it (None: nothing); needs the world's own renderer."""
        self.camera_pose: NDArray[np.float64] | None = None
        """world_T_camera of the world's own renderer (None: the default), read when it is made at the first render."""
        self._q = np.array(HOME_Q, dtype=float)  # the arm's configuration as the world last heard (SimArm starts home)
        self._shoes: list[_Shoe] = []
        self._held: int | None = None
        self._grip: NDArray[np.float64] | None = None  # shoe pose in the TCP frame while held
        self._faults: set[str] = set()
        self._sweep_faults: set[str] = set()
        """Topple faults met by a contact of the skill running now (they act on all its contacts)."""
        self.stamp = 0.0
        self.events: list[dict[str, Any]] = []
        self.last_result: sec.SectionResult | None = None
        self._rest_poses: dict[tuple[ShoeState, bool], tuple[sec.SectionPose, float]] = {}

    # ------------------------------------------------------------------------------ set-up

    def reset(self, combo: str, seed: int | None = None) -> None:
        """Put a left and a right shoe on the table in combination ``combo`` (domain.scene.COMBINATIONS)."""
        if combo not in COMBINATIONS:
            raise ValueError(f"unknown combination {combo!r}; known: {', '.join(COMBINATIONS)}")
        if seed is not None:
            self._seed = seed
        self._rng = np.random.default_rng(self._seed)
        states = _combo_states(combo, self._rng)
        for state, _ in states:
            if not self.shoe_model.has_state(str(state)):
                raise ValueError(f"shoe type {self.shoe_model.name!r} has no stable {state} state "
                                 f"(stable: {sorted(self.shoe_model.stable_states)}), so {combo!r} cannot be set up")
        if self._rng.random() < 0.5:
            states = states[::-1]
        self._shoes, self._held, self._grip, self.events = [], None, None, []
        footprints: list[NDArray[np.float64]] = []
        for (state, side), (name, hand) in zip(states, (("left", Handedness.LEFT), ("right", Handedness.RIGHT)),
                                               strict=True):
            for _ in range(500):
                x = self._rng.uniform(*SHOE_AREA[0])
                y = self._rng.uniform(*SHOE_AREA[1])
                yaw = self._rng.uniform(-np.pi, np.pi)
                shoe = self._place(name, hand, x, y, yaw, state, side)
                fp = self._footprint(shoe)
                if all(not _overlap(fp, other, 0.02) for other in footprints):
                    break
            else:
                raise RuntimeError("could not place two shoes without overlap in SHOE_AREA")
            footprints.append(fp)
            self._shoes.append(shoe)

    def _place(self, name: str, hand: Handedness, x: float, y: float, yaw: float, state: ShoeState,
               side: VisibleSide | None) -> _Shoe:
        """A shoe at rest in ``state`` with its footprint centre at (x, y): settled by the section physics."""
        roll = state_roll(state, side, hand)
        rest, centre_y = self._rest(state, math.sin(roll) > 0)
        rotation = rotation_z(yaw) @ rotation_x(rest.roll)
        u = rotation_z(yaw)[:, 1]
        position = np.array([x, y, self.table_z]) + u * (rest.y - centre_y) + np.array([0, 0, rest.z])
        return _Shoe(name, hand, rotation, position)

    def _rest(self, state: ShoeState, plus_y_up: bool) -> tuple[sec.SectionPose, float]:
        """The settled section pose of a shoe lying in ``state`` and its footprint centre (y).

        The nominal physics is deterministic and does not depend on where on the table the shoe
        lies, so it is settled once per state and side (a reset tries many places for each shoe).
        """
        key = (state, plus_y_up)
        if key not in self._rest_poses:
            pose = sec.rest_pose(self.shoe_model, state, plus_y_up)
            rest = sec.settle(self.shoe_model, pose, sec.nominal_params(self.shoe_model), max_time=2.0).pose
            self._rest_poses[key] = (rest, self._section_centre(rest))
        return self._rest_poses[key]

    def _section_centre(self, pose: sec.SectionPose) -> float:
        pts = pose.transform(np.array(self.shoe_model.outline))
        return 0.5 * float(pts[:, 0].min() + pts[:, 0].max())

    def place_shoe(self, index: int, pose: ShoePose, in_box: bool | None = None) -> None:
        """Put shoe ``index`` (0 = left, 1 = right) at ``pose`` directly (tests and scenario set-up)."""
        shoe = self._shoes[index]
        shoe.rotation = np.array(pose.rotation)
        shoe.position = np.array(pose.position)
        shoe.in_box = self._inside_box(shoe) if in_box is None else in_box

    def rest_shoe(self, index: int, x: float, y: float, yaw: float, state: ShoeState,
                  side: VisibleSide | None = None) -> None:
        """Put shoe ``index`` at rest on the table in ``state``, its footprint centred at (x, y) (scenario set-up)."""
        shoe = self._shoes[index]
        placed = self._place(shoe.name, shoe.handedness, x, y, yaw, state, side)
        shoe.rotation, shoe.position, shoe.in_box = placed.rotation, placed.position, False

    def footprints(self) -> list[NDArray[np.float64]]:
        """Each shoe's outline in plan (world xy corners of its convex footprint), in shoe order."""
        return [self._plan_footprint(shoe).corners() for shoe in self._shoes]

    def inject(self, name: str) -> None:
        """Arm a physical perturbation for the next matching event (see FAULTS; ``empty_grasp``: the next
        close reports a hold although the fingers caught nothing, a false hold signal)."""
        if name not in FAULTS:
            raise ValueError(f"unknown fault {name!r}; known: {', '.join(FAULTS)}")
        self._faults.add(name)

    # ------------------------------------------------------------------------------ hooks

    def on_arm_motion(self, t: NDArray[np.float64], q: NDArray[np.float64]) -> float | None:
        """Move the shoes the motion touched (section physics); the largest pull of the finger on them (N).

        None while a shoe is carried: its contacts (the box rim of a contact drop) are not simulated as
        forces. 0.0 when the finger's capsule passed near no shoe.
        """
        t = np.asarray(t, dtype=float)
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if len(t) == 0:
            return 0.0
        self._q = q[-1].copy()
        self.stamp += float(t[-1] - t[0])
        if self._held is not None:  # a carried shoe follows the TCP: only the pose it ends (or slips) at counts
            if "slip" in self._faults:
                self._faults.discard("slip")
                self._carry(self.robot.tcp_pose(q[len(q) // 2], self._data))
                self.events.append({"event": "slip", "shoe": self._shoes[self._held].name})
                self._release()
                return None
            self._carry(self.robot.tcp_pose(q[-1], self._data))
            return None
        poses = self._tcp_poses(q)
        force = 0.0
        for i, shoe in enumerate(self._shoes):
            if not shoe.held:
                before = (shoe.position.copy(), shoe.rotation.copy())
                force = max(force, self._sweep(i, t, poses))
                self._shove_others(i, before)
        return force

    def _tcp_poses(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """TCP poses (N x 4 x 4) along a motion: the same numbers as ``robot.tcp_pose`` per sample,
        with only the TCP frame placed after each forward kinematics (not all the model's frames)."""
        model, data, frame = self.robot.model, self._data, self.robot.tcp_frame_id
        poses = np.empty((len(q), 4, 4))
        for i, qi in enumerate(q):
            pin.forwardKinematics(model, data, qi)
            poses[i] = pin.updateFramePlacement(model, data, frame).homogeneous
        return poses

    def on_gripper(self, closed: bool, q: NDArray[np.float64]) -> bool:
        tcp = self.robot.tcp_pose(np.asarray(q, dtype=float), self._data)
        if closed:
            self._sweep_faults.clear()  # the next skill starts: a topple's perturbation ended with its skill
            if self._held is None and "empty_grasp" in self._faults:  # the hold signal lies: nothing is held
                self._faults.discard("empty_grasp")
                self.events.append({"event": "empty_grasp"})
                return True
            if self._held is None:
                index = self._graspable(tcp)
                if index is not None:
                    self._held = index
                    self._shoes[index].held = True
                    self._grip = np.linalg.inv(tcp) @ self._matrix(self._shoes[index])
                    self.events.append({"event": "grasp", "shoe": self._shoes[index].name})
            return self._held is not None
        if self._held is not None:
            self._carry(tcp)
            self._release()
        return False

    def payload_n(self) -> float:
        """The held shoe's weight (N), 0.0 with nothing in the gripper."""
        return self.shoe_model.mass * GRAVITY if self._held is not None else 0.0

    def render(self) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
        if self._renderer is None:
            from hal.sim.render import Renderer as SceneRenderer

            self._scene_renderer = SceneRenderer(world_T_camera=self.camera_pose, seed=self._seed,
                                                 shoes=(self.shoe_model,), look="station")
            self._renderer = self._scene_renderer.render
        if self.flange_attachment is None:
            return self._renderer(self.snapshot())
        if self._scene_renderer is None:
            raise RuntimeError("a flange attachment is drawn by the world's own camera renderer, but this world "
                               "was given another renderer: leave CellWorld(renderer=...) out")
        tcp = self.robot.tcp_pose(self._q, self._data)
        return self._scene_renderer.render(self.snapshot(), (self.flange_attachment.placed(tcp),))

    # ------------------------------------------------------------------------------ grasp and carry

    @staticmethod
    def _matrix(shoe: _Shoe) -> NDArray[np.float64]:
        m = np.eye(4)
        m[:3, :3] = shoe.rotation
        m[:3, 3] = shoe.position
        return m

    def _world_hull(self, shoe: _Shoe, pose: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
                    ) -> NDArray[np.float64]:
        """Corners of the shoe's solid (section hull extruded along X), world frame, 2N x 3: where it is, or
        at ``pose`` = (position, rotation)."""
        position, rotation = (shoe.position, shoe.rotation) if pose is None else pose
        hull = np.array(self.shoe_model.outline)
        half = self.shoe_model.length / 2
        local = np.vstack([np.column_stack([np.full(len(hull), sx), hull[:, 0], hull[:, 1]]) for sx in (-half, half)])
        corners: NDArray[np.float64] = local @ rotation.T + position
        return corners

    def _footprint(self, shoe: _Shoe) -> NDArray[np.float64]:
        return self._world_hull(shoe)[:, :2]

    def _graspable(self, tcp: NDArray[np.float64]) -> int | None:
        best, best_d = None, GRASP_XY
        for i, shoe in enumerate(self._shoes):
            pts = self._world_hull(shoe)
            centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            d = float(np.linalg.norm(tcp[:2, 3] - centre[:2]))
            top = float(pts[:, 2].max())
            if d <= best_d and top - GRASP_Z_BELOW <= tcp[2, 3] <= top + GRASP_Z_ABOVE:
                best, best_d = i, d
        return best

    def _carry(self, tcp: NDArray[np.float64]) -> None:
        assert self._held is not None and self._grip is not None
        m = tcp @ self._grip
        shoe = self._shoes[self._held]
        shoe.rotation, shoe.position = m[:3, :3].copy(), m[:3, 3].copy()
        shoe.in_box = False

    def _release(self) -> None:
        """Open the gripper: the held shoe falls, onto the table or into/over the box, by section physics."""
        assert self._held is not None
        index, self._held, self._grip = self._held, None, None
        shoe = self._shoes[index]
        shoe.held = False
        released_at = (shoe.position.copy(), shoe.rotation.copy())
        frame = self._section_frame(shoe)
        start = self._section_pose(shoe, frame)
        start = replace(start, y=start.y + float(self._rng.normal(0.0, RELEASE_JITTER)))
        params = sec.sample_params(self.shoe_model, self._rng, self.box_model)
        if "contact_wrong" in self._faults:
            self._faults.discard("contact_wrong")
            params = replace(params, box_friction=0.05, sole_elasticity=0.95)
        cut = self._box_cut(shoe, frame)
        first_index: int | None = None
        first = None
        if cut is not None:
            box_section, centre = cut
            start = replace(start, y=start.y - centre)
            first_index, first = self._first_in_box(index, frame, centre)
            result = sec.run_episode(self.shoe_model, start, params, box=box_section, first=first,
                                     handedness=shoe.handedness)
        else:
            centre = 0.0
            result = sec.run_episode(self.shoe_model, start, params, handedness=shoe.handedness)
        self.last_result = result
        self._apply(shoe, frame, result.pose, centre)
        if cut is not None:
            self._rest_on_end_wall(shoe)
        if first_index is not None and result.first_pose is not None:  # the drop moved the first shoe too
            moved = self._shoes[first_index]
            self._apply(moved, frame, result.first_pose, centre, keep_x=True)
            self._rest_on_end_wall(moved)
            moved.in_box = self._inside_box(moved)
        shoe.in_box = self._inside_box(shoe)
        self.events.append({"event": "release", "shoe": shoe.name, "state": result.label,
                            "placement": result.placement, "in_box": shoe.in_box})
        if not shoe.in_box:
            self._shove_others(index, released_at)

    def _on_end_wall(self, shoe: _Shoe) -> bool:
        """Whether the shoe lies over the box, reaching past an end wall (resting on its rim)."""
        rel = self._world_hull(shoe) - np.array(self.box.center)
        along, across = rel @ np.asarray(self.box.x_axis, dtype=float), rel @ np.asarray(self.box.y_axis, dtype=float)
        return bool(float(np.max(np.abs(along))) > self.box.size[0] / 2 + END_WALL_TOLERANCE
                    and float(np.max(np.abs(across))) < self.box.size[1] / 2 + END_WALL_TOLERANCE
                    and float(np.min(np.abs(along))) < self.box.size[0] / 2)

    def _rest_on_end_wall(self, shoe: _Shoe) -> None:
        """A shoe released into the box that reaches past an end wall (lowered off-centre along the box, or
        askew) cannot sink through it, as the section physics across the box would let it: that end rests
        on the wall's rim and the shoe lies pitched down into the box from it, not in the box."""
        bx = np.asarray(self.box.x_axis, dtype=float)
        length, _, height = self.box.size
        along = (self._world_hull(shoe) - np.array(self.box.center)) @ bx
        over = float(np.max(np.abs(along))) - length / 2
        if over <= END_WALL_TOLERANCE:
            return
        end = 1.0 if float(np.max(along)) >= -float(np.min(along)) else -1.0
        x = shoe.rotation[:, 0] * (1.0 if float(shoe.rotation[:, 0] @ bx) * end >= 0 else -1.0)  # towards that end
        axis = np.cross(np.array([0.0, 0.0, 1.0]), x)  # horizontal, across the shoe
        axis /= max(float(np.linalg.norm(axis)), 1e-9)
        pitch = math.asin(min(1.0, (height + self.box.wall) / self.shoe_model.length))
        turn = _rotation_about(axis, -pitch)  # lifts the end along x
        pivot = shoe.position - x * self.shoe_model.length / 2  # the other end stays on the floor
        shoe.position = pivot + turn @ (shoe.position - pivot)
        shoe.rotation = turn @ shoe.rotation
        self.events.append({"event": "on_end_wall", "shoe": shoe.name, "over_mm": round(over * 1e3, 1)})

    # ------------------------------------------------------------------------------ shoes meeting in plan

    def _plan_footprint(self, shoe: _Shoe, pose: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
                        ) -> pc.Footprint:
        """The shoe's outline in plan (where it is, or at ``pose`` = (position, rotation))."""
        rotation = shoe.rotation if pose is None else pose[1]
        x = rotation[:, 0]
        return pc.Footprint.of_points(self._world_hull(shoe, pose)[:, :2], math.atan2(x[1], x[0]), self.shoe_model.mass,
                                      self.shoe_model.upper_friction.mean)

    def box_walls(self) -> list[pc.Segment]:
        """The box's outer walls in plan: what a shoe pushed across the table stops against."""
        c = np.asarray(self.box.center, dtype=float)[:2]
        bx, by = np.asarray(self.box.x_axis, dtype=float)[:2], np.asarray(self.box.y_axis, dtype=float)[:2]
        hx, hy = self.box.size[0] / 2 + self.box.wall, self.box.size[1] / 2 + self.box.wall
        corners = [c + sx * hx * bx + sy * hy * by for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        return [((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))
                for a, b in zip(corners, corners[1:] + corners[:1], strict=True)]

    def _over_box(self, shoe: _Shoe) -> bool:
        """Whether the shoe's plan footprint is centred over the box (inside it or on its rim, poking out): the
        box's walls hold it, the table's plan-view contact (which knows only the walls' outsides) does not."""
        centre = self._plan_footprint(shoe).pose
        rel = np.array([centre.x, centre.y]) - np.asarray(self.box.center, dtype=float)[:2]
        bx, by = np.asarray(self.box.x_axis, dtype=float)[:2], np.asarray(self.box.y_axis, dtype=float)[:2]
        return bool(abs(rel @ bx) <= self.box.size[0] / 2 + self.box.wall
                    and abs(rel @ by) <= self.box.size[1] / 2 + self.box.wall)

    def _shove_others(self, index: int, before: tuple[NDArray[np.float64], NDArray[np.float64]]) -> None:
        """Shoe ``index`` moved from ``before`` (position, rotation) to where it is: every other table shoe
        it ran into on the way is pushed and turned by the plan-view contact (hal.sim.plan_contact). A shoe
        over the box (in it, or on its rim) is the box's walls' to hold: pushed in plan, which knows only
        the walls' outer faces, it went through them."""
        moved = self._shoes[index]
        if moved.in_box:  # inside its walls the section physics holds it (with the first shoe, if any)
            return
        if np.allclose(moved.position, before[0], atol=1e-6) and np.allclose(moved.rotation, before[1], atol=1e-9):
            return
        others = [j for j, s in enumerate(self._shoes)
                  if j != index and not s.held and not s.in_box and not self._over_box(s)]
        if not others:
            return
        start = self._plan_footprint(moved, before).pose
        result = pc.shove(self._plan_footprint(moved), start,
                          [self._plan_footprint(self._shoes[j]) for j in others], self.box_walls())
        for j, move in ((index, result.moving), *zip(others, result.others, strict=True)):
            if move.distance < 5e-4 and abs(move.dyaw) < 1e-3:
                continue
            shoe = self._shoes[j]
            centre = self._plan_footprint(shoe).pose
            turn = rotation_z(move.dyaw)
            pivot = np.array([centre.x, centre.y, 0.0])
            shoe.position = pivot + turn @ (shoe.position - pivot) + np.array([move.dx, move.dy, 0.0])
            shoe.rotation = turn @ shoe.rotation
            shoe.in_box = self._inside_box(shoe)
            self.events.append({"event": "blocked" if j == index else "shoved", "shoe": shoe.name, "by": moved.name,
                                "moved_mm": round(move.distance * 1e3, 1),
                                "turned_deg": round(math.degrees(move.dyaw), 1) + 0.0})

    # ------------------------------------------------------------------------------ section frames

    def _section_frame(self, shoe: _Shoe) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(origin, x_h, u): the section plane through the shoe's midpoint, u = z x X_horizontal."""
        x = shoe.rotation[:, 0].copy()
        x[2] = 0.0
        norm = float(np.linalg.norm(x))
        x = x / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])
        u = np.cross([0.0, 0.0, 1.0], x)
        return shoe.position.copy(), x, u

    def _section_pose(self, shoe: _Shoe, frame: tuple[NDArray[np.float64], ...]) -> sec.SectionPose:
        _, _, u = frame
        z_axis = shoe.rotation[:, 2]
        roll = math.atan2(-float(z_axis @ u), float(z_axis[2]))
        return sec.SectionPose(float(shoe.position @ u), float(shoe.position[2] - self.table_z), roll)

    def _apply(self, shoe: _Shoe, frame: tuple[NDArray[np.float64], ...], pose: sec.SectionPose, centre: float,
               keep_x: bool = False) -> None:
        _, x, u = frame
        y_abs = pose.y + centre
        along = float(shoe.position @ x)
        if keep_x:  # a shoe antiparallel to the frame: keep its own X, only its roll about it changes
            own = shoe.rotation[:, 0].copy()
            own[2] = 0.0
            own /= max(float(np.linalg.norm(own)), 1e-9)
            sign = 1.0 if float(own @ x) >= 0 else -1.0
            yaw = math.atan2(own[1], own[0])
            roll = pose.roll if sign > 0 else -pose.roll
        else:
            yaw = math.atan2(x[1], x[0])
            roll = pose.roll
        shoe.rotation = rotation_z(yaw) @ rotation_x(roll)
        shoe.position = x * along + u * y_abs + np.array([0.0, 0.0, self.table_z + pose.z])

    def _box_cut(self, shoe: _Shoe, frame: tuple[NDArray[np.float64], ...],
                 ) -> tuple[sec.BoxSection, float] | None:
        """The box cut along u through the shoe's midpoint, or None if the shoe is clear of the box."""
        _, _, u = frame
        pts = self._world_hull(shoe)
        mid = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        c = np.array(self.box.center)
        bx, by = self.box.x_axis, self.box.y_axis
        length, width, height = self.box.size
        t = self.box.wall
        rel = mid - c
        lx, ly = float(rel @ bx), float(rel @ by)
        if abs(lx) > length / 2 + t + 0.02 or abs(ly) > width / 2 + t + 0.06:
            return None
        # Intersect the line mid + s u with the inner rectangle.
        ux, uy = float(u @ bx), float(u @ by)
        lo, hi = -np.inf, np.inf
        for p, du, half in ((lx, ux, length / 2), (ly, uy, width / 2)):
            if abs(du) < 1e-9:
                if abs(p) > half:
                    return None
                continue
            s1, s2 = (-half - p) / du, (half - p) / du
            lo, hi = max(lo, min(s1, s2)), min(hi, max(s1, s2))
        if not np.isfinite(lo) or hi <= lo:
            return None
        wall = t / max(abs(uy), abs(ux), 1e-3)
        centre = float(mid @ u) + 0.5 * (lo + hi)
        return sec.BoxSection(hi - lo, height, wall), centre

    def _first_in_box(self, index: int, frame: tuple[NDArray[np.float64], ...], centre: float,
                      ) -> tuple[int | None, sec.SectionPose | None]:
        _, x, _ = frame
        for j, other in enumerate(self._shoes):
            if j == index or not other.in_box:
                continue
            if abs(float(other.rotation[:, 0] @ x)) < 0.7:
                continue
            pose = self._section_pose(other, frame)
            return j, replace(pose, y=pose.y - centre)
        return None, None

    # ------------------------------------------------------------------------------ sweeping pushes

    def _sweep(self, index: int, t: NDArray[np.float64], poses: NDArray[np.float64]) -> float:
        """If the finger capsule passes through shoe ``index``, run the section physics on the path;
        the finger's largest pull on the shoe (N), 0.0 when it passed by."""
        shoe = self._shoes[index]
        frame = self._section_frame(shoe)
        origin, x, u = frame
        tips = poses[:, :3, 3]
        axes = poses[:, :3, 2]
        # Sample the capsule (tip and two points up the tool axis) in the shoe's section frame.
        hit = False
        start = self._section_pose(shoe, frame)
        hull = start.transform(np.array(self.shoe_model.outline))
        half = self.shoe_model.length / 2 + sec.FINGER_RADIUS
        for k in (0.0, 0.5, 1.0):
            pts = tips - axes * sec.FINGER_LENGTH * k
            along = (pts - origin) @ x
            yz = np.column_stack([pts @ u, pts[:, 2] - self.table_z])
            near = np.abs(along) < half
            if near.any() and _points_near_hull(yz[near], hull, sec.FINGER_RADIUS + 0.003).any():
                hit = True
                break
        if not hit:
            return 0.0
        path = section_finger_path(t, poses, u, self.table_z)
        params = sec.sample_params(self.shoe_model, self._rng, self.box_model)
        for fault in SWEEP_FAULTS & self._faults:  # from the first contact on, for every contact of the skill
            self._faults.discard(fault)
            self._sweep_faults.add(fault)
        if "topple_overshoot" in self._sweep_faults:
            params = replace(params, finger_force=params.finger_force * 2.0)
        if "topple_stuck" in self._sweep_faults:  # a shoe stiffer or heavier than modelled: the finger cannot tip it
            params = replace(params, finger_force=params.finger_force * STUCK_FORCE)
        cut = self._box_cut(shoe, frame) if shoe.in_box or self._on_end_wall(shoe) else None
        box_section, centre = cut if cut is not None else (None, 0.0)
        start = replace(start, y=start.y - centre)
        # The arm and the perception behind the commanded path are off by the shoe type's placement error
        # (the same spread the calibration draws): the finger meets the shoe a few mm from where planned.
        error = float(self._rng.normal(0.0, self.shoe_model.placement_error))
        path = replace(path, y=path.y - centre + error)
        result = sec.run_episode(self.shoe_model, start, params, finger=path, box=box_section,
                                 handedness=shoe.handedness)
        self.last_result = result
        self._apply(shoe, frame, result.pose, centre)
        if cut is not None:  # the section physics across the box lays it flat again: the end wall still holds it
            self._rest_on_end_wall(shoe)
        shoe.in_box = self._inside_box(shoe)
        self.events.append({"event": "contact", "shoe": shoe.name, "state": result.label,
                            "force_n": round(result.finger_force_n, 2)})
        return result.finger_force_n

    # ------------------------------------------------------------------------------ ground truth

    def _inside_box(self, shoe: _Shoe, tol: float = 0.005) -> bool:
        pts = self._world_hull(shoe) - np.array(self.box.center)
        length, width, height = self.box.size
        lx, ly = pts @ self.box.x_axis, pts @ self.box.y_axis
        return bool(np.all(np.abs(lx) <= length / 2 + tol) and np.all(np.abs(ly) <= width / 2 + tol)
                    and float(pts[:, 2].max()) <= height + 0.02 and float(pts[:, 2].min()) >= -tol)

    def _scene_shoe(self, shoe: _Shoe) -> ShoeInScene:
        state, side = classify_rotation(shoe.rotation, shoe.handedness)
        return ShoeInScene(name=shoe.name, handedness=shoe.handedness, shoe_type=self.shoe_model.name,
                           size=self.shoe_model.size, pose=ShoePose.from_matrix(shoe.position, shoe.rotation),
                           state=state, visible_side=side, in_box=shoe.in_box, held=shoe.held)

    def snapshot(self) -> SceneSnapshot:
        return SceneSnapshot(self.table_z, self.box, self.box_model.name,
                             tuple(self._scene_shoe(s) for s in self._shoes), self.stamp)

    def dump(self) -> dict[str, Any]:
        """The ground truth as JSON-ready values (DESIGN.md ``final``): box, shoes and checks."""
        box = {"center": list(self.box.center), "size": list(self.box.size), "x_axis": self.box.x_axis.tolist()}
        shoes = []
        for s in self._shoes:
            scene = self._scene_shoe(s)
            shoes.append({"name": s.name, "position": s.position.tolist(), "x_axis": s.rotation[:, 0].tolist(),
                          "z_axis": s.rotation[:, 2].tolist(), "state": str(scene.state),
                          "visible_side": None if scene.visible_side is None else str(scene.visible_side),
                          "in_box": s.in_box})
        return {"box": box, "shoes": shoes, "checks": self.checks()}

    def checks(self) -> dict[str, bool]:
        """Eqs 6-9 on the ground truth, plus both shoes fully inside the box; ``packed`` = all of them."""
        scene = [self._scene_shoe(s) for s in self._shoes]
        if len(scene) != 2:
            return {"both_side": False, "inside_outside": False, "first_z_opposite_box_y": False,
                    "x_axes_opposite": False, "both_in_box": False, "packed": False}
        p_b = self.box.keypoints()["P_B"]
        d = [float(np.linalg.norm(s.pose.position[:2] - p_b[:2])) for s in scene]
        first, second = (scene[0], scene[1]) if d[0] <= d[1] else (scene[1], scene[0])
        y_box = self.box.y_axis
        result = {
            "both_side": all(s.state is ShoeState.SIDE for s in scene),
            "inside_outside": {s.visible_side for s in scene} == {VisibleSide.INSIDE, VisibleSide.OUTSIDE},
            "first_z_opposite_box_y": float(first.pose.z_axis @ y_box) < -0.7,
            "x_axes_opposite": float(first.pose.x_axis @ second.pose.x_axis) < -0.7,
            "both_in_box": all(s.in_box for s in self._shoes),
        }
        result["packed"] = all(result.values())
        return result


def section_finger_path(t: NDArray[np.float64], poses: NDArray[np.float64], u: NDArray[np.float64],
                        table_z: float) -> sec.FingerPath:
    """A commanded TCP path projected into a shoe's section plane: the finger path the physics is driven by.

    ``t`` (s) and ``poses`` (N x 4 x 4, TCP in the world) are the executed samples of one motion;
    ``u`` is the section's horizontal axis (unit, world), y = tip . u, z = tip height above
    ``table_z``, and phi the tool axis's tilt in the plane (0 = straight down, as
    :class:`hal.sim.section.FingerPath` has it). Repeated samples (a trajectory's end held) are dropped.
    CellWorld drives every contact with it; the bench projects a planner's plan with it
    (cell.bench.experiments), so both see a commanded path the same way.
    """
    t = np.asarray(t, dtype=float)
    tips = poses[:, :3, 3]
    axes = poses[:, :3, 2]
    a_u, a_z = axes @ u, axes[:, 2]
    phi = np.unwrap(np.arctan2(a_u, -a_z))
    keep = np.concatenate(([True], np.diff(t) > 1e-6))
    return sec.FingerPath(t[keep] - t[0], (tips @ u)[keep], tips[keep, 2] - table_z, phi[keep])


def _combo_states(combo: str, rng: np.random.Generator) -> list[tuple[ShoeState, VisibleSide | None]]:
    def side() -> VisibleSide:
        return VisibleSide.INSIDE if rng.random() < 0.5 else VisibleSide.OUTSIDE

    if combo == "side+side-io":
        return [(ShoeState.SIDE, VisibleSide.INSIDE), (ShoeState.SIDE, VisibleSide.OUTSIDE)]
    if combo == "side+side-same":
        s = side()
        return [(ShoeState.SIDE, s), (ShoeState.SIDE, s)]
    out: list[tuple[ShoeState, VisibleSide | None]] = []
    for part in combo.split("+"):
        state = ShoeState(part)
        out.append((state, side() if state is ShoeState.SIDE else None))
    return out


def _overlap(a: NDArray[np.float64], b: NDArray[np.float64], margin: float) -> bool:
    """Do two convex footprints (point sets) come closer than ``margin``? (separating axis test)."""
    from domain.catalogue.loader import _convex_hull

    ha, hb = _convex_hull(a), _convex_hull(b)
    for hull in (ha, hb):
        for i in range(len(hull)):
            e = hull[(i + 1) % len(hull)] - hull[i]
            n = np.array([-e[1], e[0]]) / max(float(np.linalg.norm(e)), 1e-12)
            pa, pb = ha @ n, hb @ n
            if pa.max() + margin < pb.min() or pb.max() + margin < pa.min():
                return False
    return True


def _points_near_hull(points: NDArray[np.float64], hull: NDArray[np.float64], margin: float) -> NDArray[np.bool_]:
    """Which points lie inside the convex (counter-clockwise) hull grown by ``margin``."""
    inside = np.ones(len(points), dtype=bool)
    for i in range(len(hull)):
        a, b = hull[i], hull[(i + 1) % len(hull)]
        e = b - a
        n = np.array([e[1], -e[0]]) / max(float(np.linalg.norm(e)), 1e-12)  # outward normal
        inside &= (points - a) @ n <= margin
    return inside


def _rotation_about(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation matrix of ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    turned: NDArray[np.float64] = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)
    return turned
