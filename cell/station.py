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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import zenoh

from behaviours import decisions
from behaviours.guards import DeviceHealth
from behaviours.perceive import CameraPerception, PerceptionSource
from behaviours.world_model import PackParams
from cell.config import StationConfig
from cell.runtime.contracts import SkillRunner
from domain.catalogue.loader import load_box, load_shoe
from domain.perceived import Perception
from domain.scene import SceneSnapshot
from hal.interfaces import Arm, Camera, Gripper, SupervisedArm
from hal.robot import HOME_Q, RobotDescription, default_robot
from hal.sim.control import SimulatedCell, SimWorldClient, possible_combos
from hal.sim.devices import DEFAULT_WATCHDOG_S
from hal.sim.faults import DeviceServing
from hal.sim.station import SimStation
from hal.sim.world import CellWorld
from hal.transport.clients import ZenohArm, ZenohCamera, ZenohDevice, ZenohGripper, connect_all
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from perception.oracle import oracle_perception
from skills.executor import PlanExecution
from skills.home import HomeParams, plan_go_home
from skills.plan import MotionPlan, SkillContext
from skills.registry import SKILLS, Selection, SkillRequest
from skills.results import MotionInterrupted, SkillStatus, precondition

PERCEPTION_MODES = ("keypointnet", "oracle")


HOME_POLL_S = 0.005
"""How often a home move looks whether it must stop (the pair loop's gate)."""


class StationSkills:
    """Plans a tree step with its registry record's planner and runs it on the station's arm and gripper."""

    def __init__(self, arm: Arm, gripper: Gripper, robot: RobotDescription) -> None:
        self.arm = arm
        self.gripper = gripper
        self.robot = robot

    def plan(self, step: decisions.Step, perception: Perception, params: PackParams) -> MotionPlan:
        """The plan of ``step`` on ``perception`` (skills.registry: the record's planner and parameters).

        Raises SkillPlanningError: a precondition failure when the shoe the step was decided for, or
        the first shoe a last-into-the-box skill needs, is not perceived; the planner's own otherwise.
        """
        spec = SKILLS.get(step.skill)
        if spec is None:
            raise precondition(f"no planner for skill {step.skill!r}")
        q = np.asarray(self.arm.read_state().q, dtype=float)
        ctx = SkillContext(perception, q, self.robot, perception.table_z)
        request = SkillRequest()
        if spec.selection is not Selection.NONE:
            where = perception.shoes_in_box if spec.selection is Selection.MISPLACED_IN_BOX else perception.shoes
            if step.shoe is None or step.shoe.index >= len(where):
                raise precondition(f"{step.skill}: the shoe it was planned for is not perceived")
            request = SkillRequest(where[step.shoe.index], step.want_visible or params.preferred_side,
                                   retry=step.retry)
        if spec.selection is Selection.LAST_INTO_BOX:
            if not perception.shoes_in_box:
                raise precondition(f"{step.skill}: no first shoe perceived in the box")
            request = SkillRequest(request.shoe, request.want_visible, perception.shoes_in_box[0].x_axis, step.retry)
        return spec.plan(ctx, request, spec.params_from(asdict(params)))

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
        plan = plan_go_home(SkillContext(Perception(), q, self.robot), HomeParams(speed_scale))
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


def planner_params(params: PackParams) -> dict[str, object]:
    """What each skill's planner gets from a tree's parameters, by skill name (what :class:`StationSkills` plans with).

    Each registry record says which tree parameters it reads (``SkillSpec.tree_params``):
    ``speed_scale`` reaches every planner, go_home's included; ``grip_pressure`` the grasp of
    place_first/second, contact_place and take_out (push and the topples close the fingers into a tip at full
    supply: nothing is gripped); ``contact_offset_m`` contact_place; ``side_topple`` topple_side.
    Every other calibration field keeps the planner's default.
    """
    tree = asdict(params)
    return {name: spec.params_from(tree) for name, spec in SKILLS.items()}


class GroundTruth(Protocol):
    """Anything that gives the simulated scene now (a CellWorld, or SimWorldClient over zenoh)."""

    def snapshot(self) -> SceneSnapshot: ...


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
    """:class:`cell.runtime.contracts.WorldControl` of a CellWorld in this process (the DirectStation's)."""

    def __init__(self, world: CellWorld) -> None:
        self.world = world

    def reset(self, combo: str, seed: int) -> dict[str, Any]:
        self.world.reset(combo, seed=seed)
        return self.world.dump()

    def dump(self) -> dict[str, Any]:
        return self.world.dump()

    def combos(self) -> list[str]:
        return possible_combos(self.world)

    def info(self) -> dict[str, Any]:
        """The shoe and box types and the combinations, as :meth:`hal.sim.control.SimWorldClient.info` gives them."""
        return {"shoe": self.world.shoe_model.name, "box": self.world.box_model.name, "combos": self.combos()}

    def snapshot(self) -> SceneSnapshot:
        return self.world.snapshot()


def shipped_weights() -> Path | None:
    """The shipped KeypointNet weights if they exist (perception/weights/keypointnet.pt), else None."""
    path = Path(__file__).resolve().parents[1] / "perception" / "weights" / "keypointnet.pt"
    return path if path.is_file() else None


def keypoint_perception(camera: Camera, config: StationConfig) -> CameraPerception:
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
    skills: SkillRunner
    health: DeviceHealth
    control: LocalWorldControl
    camera: Camera | None = None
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
        devices: dict[str, Arm | Gripper | Camera] = {"arm": station.arm, "gripper": station.gripper,
                                                      "camera": station.camera}
        source: PerceptionSource = (OraclePerception(world, noise_m, seed) if perception == "oracle" else
                                    keypoint_perception(station.camera, StationConfig(simulated=True, weights=weights)))
        return cls(world, station, source, StationSkills(station.arm, station.gripper, station.robot),
                   DeviceHealth(station.arm, devices), LocalWorldControl(world), station.camera,
                   "in-process simulated station (direct device calls, no zenoh), perception " + perception,
                   perception)

    @property
    def arm(self) -> SupervisedArm:
        """The simulated arm, called directly."""
        return self.station.arm

    @property
    def gripper(self) -> Gripper:
        return self.station.gripper

    @property
    def local_world(self) -> CellWorld:
        return self.world

    def close(self) -> None:
        self.station.close()


@dataclass
class ZenohStation:
    """A cell reached only through zenoh: HAL clients, sim world control (if simulated), perception, skills."""

    config: StationConfig
    session: zenoh.Session
    arm: ZenohArm
    gripper: ZenohGripper
    camera: ZenohCamera
    control: SimWorldClient | None
    perception: PerceptionSource
    skills: SkillRunner
    health: DeviceHealth
    perception_mode: str
    description: str = ""
    host: SimulatedCell | None = None
    _host_session: zenoh.Session | None = None
    _host_servers: DeviceServing | None = None
    _clients: list[ZenohDevice] = field(default_factory=list)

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
        clients: list[ZenohDevice] = []
        try:
            arm, gripper, camera = (ZenohArm(session, keys, t.command_s), ZenohGripper(session, keys, t.command_s),
                                    ZenohCamera(session, keys, max(t.command_s, t.capture_s)))
            control = SimWorldClient(session, keys, t.command_s) if config.simulated else None
            wanted: list[ZenohDevice] = [arm, gripper, camera] + ([] if control is None else [control])
            connect_all(wanted, clients, t.device_wait_s,
                        f"is `cell devices --sim` (or the station) running and reachable via "
                        f"{config.zenoh_config or ', '.join(config.connect)}?")
            if mode == "oracle":
                assert control is not None
                source: PerceptionSource = OraclePerception(control, config.noise_m, seed)
            else:
                source = keypoint_perception(camera, config)
            devices: dict[str, Arm | Gripper | Camera] = {"arm": arm, "gripper": gripper, "camera": camera}
            where = config.zenoh_config or ", ".join(config.connect)
            return cls(config, session, arm, gripper, camera, control, source,
                       StationSkills(arm, gripper, robot or default_robot()),
                       DeviceHealth(arm, devices), mode,
                       f"station {keys.prefix} over zenoh ({where}), perception {mode}", _clients=clients)
        except BaseException:
            for device in reversed(clients):
                device.close()
            session.close()  # type: ignore[no-untyped-call]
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
                host_session.close()  # type: ignore[no-untyped-call]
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
            self.session.close()  # type: ignore[no-untyped-call]
        if self._host_servers is not None:
            self._host_servers.close()
            self._host_servers = None
        if self.host is not None:
            self.host.close()
        if self._host_session is not None and not self._host_session.is_closed():
            self._host_session.close()  # type: ignore[no-untyped-call]


def _listen_on_free_port(tries: int = 5) -> tuple[zenoh.Session, str]:
    """A loopback peer listening on a free port (another process may take a port between pick and bind)."""
    last: Exception | None = None
    for _ in range(tries):
        endpoint = free_loopback_endpoint()
        try:
            return open_session(loopback_config(listen=[endpoint])), endpoint
        except ConnectionError as exc:
            last = exc
    raise ConnectionError(f"no free loopback port to serve the embedded station: {last}")
