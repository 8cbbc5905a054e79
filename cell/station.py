"""Stations for `cell run`: the controller's view of a cell (devices, world control, perception, skills).

- :class:`ZenohStation` is the product path. Its arm, gripper and camera are the zenoh clients of
  ``hal.transport`` and, on a simulated station, the world is reset and read through the sim control
  keys (:mod:`hal.sim.control`). ``ZenohStation.embedded(...)`` is ``cell run``'s default: a
  :class:`hal.sim.control.SimulatedCell` served on a loopback zenoh peer in this process, reached
  through exactly the clients a remote station gets. ``ZenohStation.connect(config)`` reaches the
  station of a ``station.toml`` (``cell devices --sim`` in another process, or real devices).
- :class:`DirectStation` is the in-process shortcut for tests and benchmarks only: the simulated
  devices are called directly, no zenoh (same world, physics and skills; several times faster).

:class:`StationSkills` is the packing tree's skill backend over the planners of :mod:`skills`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from behaviours import decisions
from behaviours.guards import DeviceHealth
from behaviours.perceive import CameraPerception, PerceptionSource
from behaviours.world_model import PackParams
from cell.config import StationConfig
from domain.catalogue.loader import load_box, load_shoe
from domain.perceived import Perception
from domain.scene import SceneSnapshot
from hal.robot import HOME_Q, RobotDescription, default_robot
from hal.sim.control import SimulatedCell, SimWorldClient, possible_combos
from hal.sim.devices import DEFAULT_WATCHDOG_S
from hal.sim.faults import DeviceServing
from hal.sim.station import SimStation
from hal.sim.world import CellWorld
from hal.transport.clients import ZenohArm, ZenohCamera, ZenohGripper
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from perception.oracle import oracle_perception
from skills.contact_place import plan_contact_place
from skills.executor import PlanExecution
from skills.params import ContactPlaceParams, PickPlaceParams, PushParams, ToppleParams
from skills.place import plan_pick_and_place_first, plan_pick_and_place_second
from skills.plan import ArmMotion, MotionPlan, SkillContext
from skills.push import plan_push
from skills.results import MotionInterrupted, SkillStatus, precondition
from skills.topple import plan_topple_side, plan_topple_top
from skills.trajectory import joint_move_segment

PERCEPTION_MODES = ("keypointnet", "oracle")


HOME_POLL_S = 0.005
"""How often a home move looks whether it must stop (the pair loop's gate)."""


class StationSkills:
    """Plans a tree step with the matching planner and runs it on the station's arm and gripper."""

    def __init__(self, arm: Any, gripper: Any, robot: RobotDescription) -> None:
        self.arm = arm
        self.gripper = gripper
        self.robot = robot

    def plan(self, step: decisions.Step, perception: Perception, params: PackParams) -> MotionPlan:
        q = np.asarray(self.arm.read_state().q, dtype=float)
        if step.skill == decisions.GO_HOME:
            return _home_plan(q, self.robot, params.speed_scale)
        if step.shoe is None or step.shoe.index >= len(perception.shoes):
            raise precondition(f"{step.skill}: the shoe it was planned for is not perceived")
        ctx = SkillContext(perception, q, self.robot, perception.table_z)
        shoe = perception.shoes[step.shoe.index]
        given = planner_params(params)
        if step.skill == decisions.PUSH:
            return plan_push(ctx, shoe, step.want_visible or params.preferred_side, given.push)
        if step.skill == decisions.TOPPLE_SIDE:
            return plan_topple_side(ctx, shoe, params=given.topple_side)
        if step.skill == decisions.TOPPLE_TOP:
            return plan_topple_top(ctx, shoe, step.want_visible or params.preferred_side, params=given.topple_top)
        if step.skill == decisions.PLACE_FIRST:
            return plan_pick_and_place_first(ctx, shoe, given.pick_place)
        if not perception.shoes_in_box:
            raise precondition(f"{step.skill}: no first shoe perceived in the box")
        first_x = perception.shoes_in_box[0].x_axis
        if step.skill == decisions.PLACE_SECOND:
            return plan_pick_and_place_second(ctx, shoe, first_x, given.pick_place)
        if step.skill == decisions.CONTACT_PLACE:
            return plan_contact_place(ctx, shoe, first_x, params=given.contact_place)
        raise precondition(f"no planner for skill {step.skill!r}")

    def home(self, speed_scale: float = 0.5, tolerance: float = 1e-3, *,
             interrupted: Callable[[], str | None] | None = None) -> float:
        """Move the arm home now if it is elsewhere (between pairs); returns the motion's duration (s).

        ``interrupted`` is asked every HOME_POLL_S while the arm moves: when it names a reason (an
        operator's stop, a hold) the motion is cancelled, the arm halted and MotionInterrupted raised.
        Raises RuntimeError naming the executor's reason if the move fails.
        """
        q = np.asarray(self.arm.read_state().q, dtype=float)
        if float(np.max(np.abs(q - np.array(HOME_Q)))) <= tolerance:
            return 0.0
        if interrupted is not None and (reason := interrupted()) is not None:
            raise MotionInterrupted(reason)
        plan = _home_plan(q, self.robot, speed_scale)
        execution = self.start(plan)
        while (result := execution.wait(HOME_POLL_S)) is None:
            if interrupted is not None and (reason := interrupted()) is not None:
                execution.cancel()
                raise MotionInterrupted(reason)
        if result.status is not SkillStatus.SUCCESS:
            raise RuntimeError(f"could not send the arm home: {result.message}")
        return float(plan.steps[0].duration)

    def start(self, plan: MotionPlan) -> PlanExecution:
        execution = PlanExecution(plan, self.arm, self.gripper)
        execution.start()
        return execution


@dataclass(frozen=True)
class PlannerParams:
    """What each planner gets from a tree's parameters (:func:`planner_params`)."""

    push: PushParams
    topple_side: ToppleParams
    topple_top: ToppleParams
    pick_place: PickPlaceParams
    """pick_and_place_first and pick_and_place_second."""
    contact_place: ContactPlaceParams


def planner_params(params: PackParams) -> PlannerParams:
    """The one mapping from a tree's parameters to the planners' (the skill backend plans through it).

    ``speed_scale`` reaches every planner (go_home takes it directly); ``grip_pressure`` the grasp of
    pick_and_place_first/second and contact_place (push and the topples close the fingers into a tip at
    full supply: nothing is gripped); ``contact_offset_m`` contact_place; ``side_topple`` topple_side.
    Every other calibration field keeps the planner's default.
    """
    speed, grip = params.speed_scale, params.grip_pressure
    return PlannerParams(
        push=PushParams(speed_scale=speed),
        topple_side=ToppleParams(speed_scale=speed, side_rotation=params.side_topple),
        topple_top=ToppleParams(speed_scale=speed),
        pick_place=PickPlaceParams(speed_scale=speed, grip_pressure=grip),
        contact_place=ContactPlaceParams(speed_scale=speed, grip_pressure=grip, offset_m=params.contact_offset_m),
    )


def _home_plan(q: NDArray[np.float64], robot: RobotDescription, speed_scale: float) -> MotionPlan:
    segment = joint_move_segment(q, np.array(HOME_Q), robot.limits, speed_scale)
    return MotionPlan("go_home", (ArmMotion(segment, "back to home"),), "arm at home", segment.duration)


class GroundTruth(Protocol):
    """Anything that gives the simulated scene now (a CellWorld, or SimWorldClient over zenoh)."""

    def snapshot(self) -> SceneSnapshot: ...


class WorldControl(Protocol):
    """Sim-only control of the world per pair: reset, ground truth, possible combinations."""

    def reset(self, combo: str, seed: int) -> Any: ...

    def dump(self) -> dict[str, Any]: ...

    def combos(self) -> list[str]: ...


class OraclePerception:
    """Ground-truth perception of the simulated world (optionally with seeded keypoint noise)."""

    def __init__(self, world: GroundTruth, noise_m: float = 0.0, seed: int | None = None) -> None:
        self.world = world
        self.noise_m = noise_m
        self.seed = seed
        self.count = 0

    def perceive(self) -> Perception:
        self.count += 1
        seed = None if self.seed is None else self.seed * 1000 + self.count
        return oracle_perception(self.world.snapshot(), noise_m=self.noise_m, seed=seed)


class LocalWorldControl:
    """:class:`WorldControl` of a CellWorld in this process (the DirectStation's)."""

    def __init__(self, world: CellWorld) -> None:
        self.world = world

    def reset(self, combo: str, seed: int) -> dict[str, Any]:
        self.world.reset(combo, seed=seed)
        return self.world.dump()

    def dump(self) -> dict[str, Any]:
        return self.world.dump()

    def combos(self) -> list[str]:
        return possible_combos(self.world)

    def snapshot(self) -> SceneSnapshot:
        return self.world.snapshot()


class PresenceView:
    """A zenoh client as :class:`behaviours.guards.DeviceHealth` sees a device: connected and alive."""

    def __init__(self, client: Any) -> None:
        self.client = client

    @property
    def is_connected(self) -> bool:
        return bool(self.client.is_connected)

    def alive(self) -> bool:
        return bool(self.client.device_present())


def shipped_weights() -> Path | None:
    """The shipped KeypointNet weights if they exist (perception/weights/keypointnet.pt), else None."""
    path = Path(__file__).resolve().parents[1] / "perception" / "weights" / "keypointnet.pt"
    return path if path.is_file() else None


def keypoint_perception(camera: Any, config: StationConfig) -> CameraPerception:
    """Camera capture over the HAL -> KeypointNet Perceiver with the station's camera pose and table."""
    from perception.pipeline import Perceiver  # torch is imported only when KeypointNet is used

    weights = config.weights or shipped_weights()
    if weights is None:
        raise FileNotFoundError("KeypointNet weights not found: perception/weights/keypointnet.pt is not shipped "
                                "yet and the station config gives no perception.weights (use --perception oracle)")
    perceiver = Perceiver(weights=weights, intrinsics=camera.info().intrinsics,
                          world_T_camera=config.camera_pose, table_z=config.table_z)
    return CameraPerception(camera, perceiver, read_timeout_s=config.timeouts.capture_s)


@dataclass
class DirectStation:
    """In-process shortcut (tests, benchmarks): simulated devices called directly, no zenoh.

    Perception is the oracle by default; ``perception="keypointnet"`` reads the simulated camera
    directly and runs the KeypointNet pipeline on its frames (what `cell bench packing --perception
    keypointnet` measures without the transport).
    """

    world: CellWorld
    station: SimStation
    perception: PerceptionSource
    skills: StationSkills
    health: DeviceHealth
    control: LocalWorldControl
    camera: Any = None
    description: str = "in-process simulated station (direct device calls, no zenoh), perception oracle"
    perception_mode: str = "oracle"

    @classmethod
    def create(cls, shoe: str, box: str, seed: int = 0, noise_m: float = 0.0,
               time_scale: float = math.inf, perception: str = "oracle",
               weights: Path | None = None) -> DirectStation:
        if perception not in PERCEPTION_MODES:
            raise ValueError(f"perception mode {perception!r}: expected one of {', '.join(PERCEPTION_MODES)}")
        world = CellWorld(load_shoe(shoe), load_box(box), seed=seed)
        station = SimStation(hooks=world, time_scale=time_scale)
        devices = {"arm": station.arm, "gripper": station.gripper, "camera": station.camera}
        source: PerceptionSource = (OraclePerception(world, noise_m, seed) if perception == "oracle" else
                                    keypoint_perception(station.camera, StationConfig(simulated=True, weights=weights)))
        return cls(world, station, source, StationSkills(station.arm, station.gripper, station.robot),
                   DeviceHealth(station.arm, devices), LocalWorldControl(world), station.camera,
                   "in-process simulated station (direct device calls, no zenoh), perception " + perception,
                   perception)

    @property
    def local_world(self) -> CellWorld:
        return self.world

    def close(self) -> None:
        self.station.close()


@dataclass
class ZenohStation:
    """A cell reached only through zenoh: HAL clients, sim world control (if simulated), perception, skills."""

    config: StationConfig
    session: Any
    arm: ZenohArm
    gripper: ZenohGripper
    camera: ZenohCamera
    control: SimWorldClient | None
    perception: PerceptionSource
    skills: StationSkills
    health: DeviceHealth
    perception_mode: str
    description: str = ""
    host: SimulatedCell | None = None
    _host_session: Any = None
    _host_servers: DeviceServing | None = None
    _clients: list[Any] = field(default_factory=list)

    @classmethod
    def connect(cls, config: StationConfig, perception: str | None = None, seed: int | None = None,
                robot: RobotDescription | None = None) -> ZenohStation:
        """Open a session from ``config``, connect the clients and wait for the devices (ConnectionError if absent)."""
        mode = perception or config.perception
        if mode not in PERCEPTION_MODES:
            raise ValueError(f"perception mode {mode!r}: expected one of {', '.join(PERCEPTION_MODES)}")
        if mode == "oracle" and not config.simulated:
            raise ValueError("perception 'oracle' needs a simulated station (station.simulated = true)")
        session = open_session(config.zenoh())
        keys = config.keys
        t = config.timeouts
        clients: list[Any] = []
        try:
            arm, gripper, camera = (ZenohArm(session, keys, t.command_s), ZenohGripper(session, keys, t.command_s),
                                    ZenohCamera(session, keys, max(t.command_s, t.capture_s)))
            control = SimWorldClient(session, keys, t.command_s) if config.simulated else None
            for client in (arm, gripper, camera, control):
                if client is None:
                    continue
                client.connect()
                clients.append(client)
            for client in clients:
                if not client.wait_for_device(t.device_wait_s):
                    raise ConnectionError(f"no {client.device} on {keys.prefix} within {t.device_wait_s} s: "
                                          f"is `cell devices --sim` (or the station) running and reachable via "
                                          f"{config.zenoh_config or ', '.join(config.connect)}?")
            if mode == "oracle":
                assert control is not None
                source: PerceptionSource = OraclePerception(control, config.noise_m, seed)
            else:
                source = keypoint_perception(camera, config)
            devices = {"arm": PresenceView(arm), "gripper": PresenceView(gripper), "camera": PresenceView(camera)}
            where = config.zenoh_config or ", ".join(config.connect)
            return cls(config, session, arm, gripper, camera, control, source,
                       StationSkills(arm, gripper, robot or default_robot()),
                       DeviceHealth(arm, devices), mode,
                       f"station {keys.prefix} over zenoh ({where}), perception {mode}", _clients=clients)
        except BaseException:
            for client in reversed(clients):
                client.close()
            session.close()
            raise

    @classmethod
    def embedded(cls, shoe: str, box: str, seed: int = 0, perception: str = "oracle", time_scale: float = math.inf,
                 noise_m: float = 0.0, cell_id: str = "cell0", weights: Path | None = None,
                 state_rate_hz: float = 500.0, watchdog_s: float | None = DEFAULT_WATCHDOG_S) -> ZenohStation:
        """``cell run``'s default: a simulated cell served on a loopback peer here, reached over zenoh.

        The simulated arm's watchdog (``watchdog_s`` real seconds, None: off) waits for the heartbeat
        the controller's arm client sends over zenoh, as it does in ``cell devices --sim``.
        """
        host = SimulatedCell(shoe, box, seed=seed, time_scale=time_scale, state_rate_hz=state_rate_hz)
        host.station.arm.watchdog_s = watchdog_s
        keys = KeySpace(cell_id)
        try:
            host_session, endpoint = _listen_on_free_port()
            servers: DeviceServing | None = None
            try:
                servers = DeviceServing(host_session, keys, host.station, host.serve(host_session, keys))
                config = StationConfig(cell_id=cell_id, simulated=True, connect=(endpoint,), perception=perception,
                                       noise_m=noise_m, weights=weights, table_z=host.world.table_z)
                station = cls.connect(config, seed=seed, robot=host.station.robot)
            except BaseException:  # the servers' threads stop before the session and the devices they read
                if servers is not None:
                    servers.close()
                host_session.close()
                raise
        except BaseException:
            host.close()
            raise
        station.host, station._host_session, station._host_servers = host, host_session, servers
        station.description = (f"embedded simulated station {keys.prefix} ({shoe} shoes, {box} box) served on "
                               f"{endpoint} and reached over zenoh, perception {station.perception_mode}")
        return station

    @property
    def local_world(self) -> CellWorld | None:
        """The simulator's world when it runs in this process (embedded), for recording section pictures."""
        return None if self.host is None else self.host.world

    def close(self) -> None:
        for client in reversed(self._clients):
            client.close()
        self._clients.clear()
        if not self.session.is_closed():
            self.session.close()
        if self._host_servers is not None:
            self._host_servers.close()
            self._host_servers = None
        if self.host is not None:
            self.host.close()
        if self._host_session is not None and not self._host_session.is_closed():
            self._host_session.close()


def _listen_on_free_port(tries: int = 5) -> tuple[Any, str]:
    """A loopback peer listening on a free port (another process may take a port between pick and bind)."""
    last: Exception | None = None
    for _ in range(tries):
        endpoint = free_loopback_endpoint()
        try:
            return open_session(loopback_config(listen=[endpoint])), endpoint
        except ConnectionError as exc:
            last = exc
    raise ConnectionError(f"no free loopback port to serve the embedded station: {last}")
