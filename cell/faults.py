"""Named, seeded fault injection into the simulated station (``cell run --fault NAME[@STEP]``, ``[faults]``).

Every fault acts on the simulated devices or world, never on a skill's result: the world gets a
physical perturbation (:meth:`hal.sim.world.CellWorld.inject`), the arm a protective or emergency
stop half-way through a trajectory, the gripper fails to close, the camera drops or spoils a frame,
device servers stop serving (liveliness goes), the controller's heartbeat falls silent mid-motion,
or a flood of malformed messages hits the command keys. What the tree and the cell make of it is
then decided by the physics, the arm's watchdog and the safety guards.

``@STEP`` is the N-th skill started in the pair (1-based); without it the fault fires at the first
skill it applies to (slip: a transfer, topple_overshoot: a topple, contact_wrong: a contact place).
Each requested fault fires at most once per pair, in every pair of the run.

:class:`FaultInjector` is the controller's side: it wraps the station's skills to see each skill
start and decides what fires when; the acting out is done by a :class:`hal.sim.faults.FaultActuator`
where the simulator runs (this process for the in-process and embedded stations, ``cell devices
--sim`` reached over ``sim/fault`` for a station of a ``station.toml``). ``injector.motions`` (local
simulator only) records every arm execute request, so tests can assert that no motion followed a stop.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from behaviours import decisions
from behaviours.world_model import PackParams
from cell.runtime.contracts import RunningSkill, SkillRunner, Station
from cell.station import DirectStation, OraclePerception, ZenohStation
from domain.perceived import Perception
from hal.interfaces import Camera, DeviceError
from hal.sim.faults import LINK_DROP_S, FaultActuator, MotionLog, RemoteFaults
from skills.plan import MotionPlan
from skills.registry import SKILLS, Kind
from skills.results import SkillResult

__all__ = ["CATALOGUE", "LINK_DROP_S", "CameraCheckedOracle", "FaultInjector", "FaultRequest", "MotionLog",
           "parse_fault", "parse_faults"]

TRANSFER_SKILLS = frozenset(name for name, spec in SKILLS.items() if spec.grasps)
"""Skills that carry a shoe (skills.registry: ``grasps``)."""
TOPPLE_SKILLS = frozenset(name for name, spec in SKILLS.items() if spec.kind is Kind.REORIENTATION)
"""Skills that turn a shoe over on the table (skills.registry: a reorientation)."""


@dataclass(frozen=True)
class FaultKind:
    """One entry of the catalogue: what it does and the skills it may fire at (None: any skill)."""

    name: str
    description: str
    applies_to: frozenset[str] | None = None
    needs_zenoh: bool = False


CATALOGUE: dict[str, FaultKind] = {f.name: f for f in (
    FaultKind("slip", "the shoe slips out of the gripper half-way through a transfer", TRANSFER_SKILLS),
    FaultKind("topple_overshoot", "a topple pushes twice as hard as planned (the shoe overshoots)", TOPPLE_SKILLS),
    FaultKind("topple_stuck", "a topple pushes a tenth as hard as planned (the shoe does not tip)", TOPPLE_SKILLS),
    FaultKind("contact_wrong", "a contact drop lands wrong (slippery box, bouncy sole)",
              frozenset({decisions.CONTACT_PLACE, decisions.CONTACT_PLACE_FIRST})),
    FaultKind("camera_lost", "the next frame is not delivered: the capture times out"),
    FaultKind("camera_black", "the next frame is black (camera covered, lights off)"),
    FaultKind("depth_holes", "the next frame's depth image is mostly holes"),
    FaultKind("camera_stall", "the next capture hangs for the caller's whole read timeout, then fails"),
    FaultKind("protective_stop", "the arm makes a protective stop half-way through a trajectory"),
    FaultKind("estop", "the arm makes an emergency stop half-way through a trajectory"),
    FaultKind("gripper_no_close", "the gripper does not close on the next close command: nothing is held"),
    FaultKind("empty_grasp", "the next grasp reports a hold though the fingers caught nothing (a false hold "
                             "signal): only the shoe's missing weight tells", TRANSFER_SKILLS),
    FaultKind("device_killed", "the simulated devices stop serving mid-trajectory (liveliness goes, the arm "
                               "stops); they come back only by FaultInjector.revive()"),
    FaultKind("camera_killed", "the camera stops serving once the skill has ended, while nothing moves (its "
                               "liveliness goes); it comes back only by FaultInjector.revive()"),
    FaultKind("link_drop", "the link to the devices drops mid-trajectory for LINK_DROP_S seconds, then returns"),
    FaultKind("heartbeat_stall", "the controller's heartbeat stops half-way through a trajectory (the "
                                 "controller stalls); the arm's watchdog must stop the arm", needs_zenoh=True),
    FaultKind("malformed_flood", "malformed messages flood arm/execute and gripper/command during a skill",
              needs_zenoh=True),
    FaultKind("capture_flood", "another client floods camera/capture during a skill (requests it waits 0.2 s "
                               "for each), ahead of the controller's next capture", needs_zenoh=True),
)}

FLOOD_MESSAGES = 200
FLOOD_CAPTURES = 200
"""capture_flood: requests queued at once; rendering them all would take far longer than a read timeout."""
FLOOD_CAPTURE_WAIT_S = 0.2
AFTER_SKILL = frozenset({"camera_killed"})
"""Faults acted out when the skill they fired at has ended (nothing moves then)."""


@dataclass(frozen=True)
class FaultRequest:
    """A fault to fire once per pair: at skill ``step`` (1-based), or the first it applies to if None."""

    name: str
    step: int | None = None

    def __str__(self) -> str:
        return self.name if self.step is None else f"{self.name}@{self.step}"


def parse_fault(text: str) -> FaultRequest:
    """``NAME`` or ``NAME@STEP``; ValueError naming the problem (unknown name, bad step)."""
    name, _, step_text = text.strip().partition("@")
    if name not in CATALOGUE:
        raise ValueError(f"unknown fault {name!r}; known: {', '.join(CATALOGUE)}")
    if not step_text:
        return FaultRequest(name)
    try:
        step = int(step_text)
    except ValueError:
        raise ValueError(f"fault {text!r}: the step after @ must be a whole number, got {step_text!r}") from None
    if step < 1:
        raise ValueError(f"fault {text!r}: the step is 1-based (the N-th skill of the pair), got {step}")
    return FaultRequest(name, step)


def parse_faults(texts: Iterable[str]) -> tuple[FaultRequest, ...]:
    return tuple(parse_fault(t) for t in texts)


@dataclass(frozen=True)
class Fired:
    """A fault that fired: pair index, name, the skill and its 1-based step, wall time (monotonic)."""

    pair: int
    name: str
    skill: str
    step: int
    time: float


class FaultInjector:
    """Fires the requested faults into a simulated station (see module docstring).

    ``schedule(pair_index)``, if given, replaces ``requests`` per pair (the soak test's random faults).
    ``seed`` seeds the depth holes. Thread-safe enough for the arm's control loop, the camera's
    capture thread and the tree's thread: the state it shares is set once per pair and read after.
    """

    def __init__(self, requests: Sequence[FaultRequest] = (), *, seed: int = 0,
                 schedule: Callable[[int], Sequence[FaultRequest]] | None = None) -> None:
        self.requests = tuple(requests)
        self.schedule = schedule
        self.seed = seed
        self.fired: list[Fired] = []
        self.actuator: FaultActuator | RemoteFaults | None = None
        self._pair = -1
        self._pending: list[FaultRequest] = []
        self._step = 0
        self._skill = ""
        self._station: Station | None = None
        self._after_skill: list[str] = []

    # ------------------------------------------------------------------------------ wiring

    def attach(self, station: Station) -> FaultInjector:
        """Wrap the station's skills (to count steps) and reach its simulator (ValueError if it cannot take them)."""
        actuator = _actuator(station, self.seed)
        for request in self.requests:
            if CATALOGUE[request.name].needs_zenoh and not isinstance(station, ZenohStation):
                raise ValueError(f"fault {request.name!r} needs the zenoh station (not --in-process)")
            if request.name in FLOODS:
                assert isinstance(station, ZenohStation)  # every flood needs zenoh (checked above)
                if station.config.zenoh_config is not None:
                    raise ValueError(f"fault {request.name!r} floods from a loopback session; this station is "
                                     "reached through an explicit zenoh config file")
                continue
            why = actuator.applies(request.name)
            if why is not None:
                raise ValueError(why)
        self._station, self.actuator = station, actuator
        station.skills = _CountingSkills(station.skills, self)
        return self

    @property
    def motions(self) -> MotionLog:
        """Execute requests the simulated arm received (empty for a remote simulator)."""
        return self.actuator.motions if isinstance(self.actuator, FaultActuator) else _NO_MOTIONS

    @property
    def stops(self) -> list[tuple[str, float]]:
        """Every stop or kill the local simulator acted out (name, monotonic time); empty for a remote one."""
        return list(self.actuator.stops) if isinstance(self.actuator, FaultActuator) else []

    @property
    def delivered(self) -> list[str]:
        """Camera and gripper faults the local simulator's devices acted out; empty for a remote one."""
        return list(self.actuator.delivered) if isinstance(self.actuator, FaultActuator) else []

    def _acting(self) -> FaultActuator | RemoteFaults:
        if self.actuator is None:
            raise RuntimeError("the fault injector is not attached to a station: call attach(station) first")
        return self.actuator

    def begin_pair(self, index: int, resume: bool = False) -> None:
        """A pair starts (or resumes after a hold: its step count and pending faults carry on)."""
        if resume and index == self._pair:
            return
        self._pair, self._step = index, 0
        self._pending = list(self.schedule(index) if self.schedule is not None else self.requests)

    # ------------------------------------------------------------------------------ firing

    def on_skill_start(self, skill: str) -> None:
        """Called as each skill starts: fire the pending faults due at this step."""
        self._step += 1
        self._skill = skill
        for request in list(self._pending):
            kind = CATALOGUE[request.name]
            applies = kind.applies_to is None or skill in kind.applies_to
            due = (self._step >= request.step) if request.step is not None else applies
            if due and (applies or request.step is not None):
                self._pending.remove(request)
                self._fire(request.name)

    def _fire(self, name: str) -> None:
        self.fired.append(Fired(self._pair, name, self._skill, self._step, time.monotonic()))
        if name in AFTER_SKILL:
            self._after_skill.append(name)
        elif name in FLOODS:
            station = self._station
            assert isinstance(station, ZenohStation)  # attach() lets a flood through only on a zenoh station
            threading.Thread(target=FLOODS[name], args=(station,), name=name, daemon=True).start()
        else:
            self._acting().fire(name)

    def on_skill_end(self) -> None:
        """Called once as each skill's execution ends: fire what waits for the end (camera_killed)."""
        due, self._after_skill = self._after_skill, []
        for name in due:
            self._acting().fire(name)

    def kill(self) -> None:
        """The devices stop serving now (as ``device_killed`` does mid-motion); the simulator must run here."""
        actuator = self._acting()
        if not isinstance(actuator, FaultActuator):
            raise ValueError("kill needs the simulator in this process (the in-process or embedded station); "
                             "a remote one takes only the catalogue's faults over sim/fault")
        actuator.kill()

    def revive(self) -> None:
        """The devices are back (serving again / connected); the cell still waits for the operator."""
        self._acting().revive()

    def reset_arm(self) -> None:
        """The operator's reset at the arm after a protective or emergency stop."""
        self._acting().reset_arm()



def _malformed_flood(station: ZenohStation) -> None:
    """Malformed payloads on arm/execute and gripper/command from a second session (a rogue peer)."""
    keys = station.config.keys
    with _second_session(station) as session:
        junk = (b"", b"{", b"\xff\xfe", b'{"schema": "nope"}', b"[1, 2, 3]", b'{"points": "x"}')
        for i in range(FLOOD_MESSAGES):
            payload = junk[i % len(junk)]
            key = keys.arm_execute if i % 2 == 0 else keys.gripper_command
            session.put(key, payload)
            for reply in session.get(key, payload=payload, timeout=0.5):
                del reply  # the server's refusal; only that it answers, not what


def _capture_flood(station: ZenohStation) -> None:
    """FLOOD_CAPTURES capture requests at once from a second session that waits FLOOD_CAPTURE_WAIT_S for each."""
    from hal.messages import CAPTURE_SCHEMA, dumps

    request = dumps({"schema": CAPTURE_SCHEMA, "valid_for_s": FLOOD_CAPTURE_WAIT_S})
    with _second_session(station) as session:
        pending = [session.get(station.config.keys.camera_capture, payload=request, timeout=FLOOD_CAPTURE_WAIT_S)
                   for _ in range(FLOOD_CAPTURES)]
        for replies in pending:
            for reply in replies:
                del reply  # frames or "dropped"; the flood only asks


@contextlib.contextmanager
def _second_session(station: ZenohStation) -> Iterator[Any]:
    from hal.transport.config import loopback_config, open_session

    session = open_session(loopback_config(connect=list(station.config.connect)))
    try:
        yield session
    finally:
        session.close()  # type: ignore[no-untyped-call]


FLOODS: dict[str, Callable[[ZenohStation], None]] = {"malformed_flood": _malformed_flood, "capture_flood": _capture_flood}
"""Faults acted out by a second zenoh session of the controller's process, on a thread of their own."""

_NO_MOTIONS = MotionLog()


def _actuator(station: Station, seed: int) -> FaultActuator | RemoteFaults:
    """Where the faults are acted out: the simulator in this process, or a remote one over sim/fault."""
    if isinstance(station, ZenohStation) and station.host is not None:  # embedded: SimulatedCell served here
        host = station.host
        return FaultActuator(host.world, host.station, station._host_servers, seed=seed,
                             heartbeat=station.arm.heartbeat_sender).attach()
    if isinstance(station, DirectStation):
        return FaultActuator(station.world, station.station, None, seed=seed).attach()
    if isinstance(station, ZenohStation) and station.config.simulated:
        config = station.config
        remote = RemoteFaults(station.session, config.keys, config.timeouts.command_s)
        remote.connect()
        try:
            remote.status()
        except DeviceError as exc:
            remote.close()
            raise ValueError(f"the simulated station does not take faults over sim/fault ({exc}); start it with "
                             "a `cell devices --sim` that serves sim/fault") from exc
        station._clients.append(remote)
        return remote
    raise ValueError("fault injection needs a simulated station (DirectStation, the embedded station, or a "
                     "station.toml with station.simulated = true); a real station cannot be perturbed")


class _CountingSkills:
    """The station's skill backend, telling the injector when each skill starts."""

    def __init__(self, skills: SkillRunner, injector: FaultInjector) -> None:
        self._skills, self._injector = skills, injector

    def plan(self, step: decisions.Step, perception: Perception, params: PackParams) -> MotionPlan:
        return self._skills.plan(step, perception, params)

    def start(self, plan: MotionPlan) -> RunningSkill:
        self._injector.on_skill_start(plan.skill)
        return _WatchedExecution(self._skills.start(plan), self._injector.on_skill_end)

    def home(self, speed_scale: float = 0.5, tolerance: float = 1e-3, *,
             interrupted: Callable[[], str | None] | None = None) -> float:
        return self._skills.home(speed_scale, tolerance, interrupted=interrupted)


class _WatchedExecution:
    """A running skill that tells ``on_end`` once, the first time its poll returns a result."""

    def __init__(self, execution: RunningSkill, on_end: Callable[[], None]) -> None:
        self._execution, self._on_end, self._ended = execution, on_end, False

    @property
    def running(self) -> bool:
        return self._execution.running

    def poll(self) -> SkillResult | None:
        result = self._execution.poll()
        if result is not None and not self._ended:
            self._ended = True
            self._on_end()
        return result

    def wait(self, timeout: float | None = None) -> SkillResult | None:
        """The execution's own wait (the pair loop's pause); the end is told by the next ``poll``."""
        return self._execution.wait(timeout)

    def cancel(self) -> bool:
        return self._execution.cancel()


class CameraCheckedOracle:
    """Oracle perception that first captures a frame through the camera and rejects an unusable one.

    Ground truth needs no picture, so plain oracle perception never sees a camera fault. This source
    does what the KeypointNet pipeline does first (perception/pipeline.py): a capture error or a black
    or hole-ridden frame gives a Perception with ``problems`` instead of ground truth.
    """

    def __init__(self, camera: Camera, oracle: OraclePerception, read_timeout_s: float = 5.0) -> None:
        self.camera, self.oracle, self.read_timeout_s = camera, oracle, read_timeout_s

    def perceive(self) -> Perception:
        frame = self.camera.read(timeout=self.read_timeout_s)
        problems = []
        if int(np.max(frame.color)) < 12:
            problems.append("colour image is black (camera covered, lights off or no image)")
        valid = float((np.asarray(frame.depth) > 0).mean())
        if valid < 0.2:
            problems.append(f"depth image has almost no readings ({valid:.0%} valid pixels)")
        if problems:
            return Perception(problems=tuple(problems), table_z=self.oracle.world.snapshot().table_z,
                              stamp=frame.stamp)
        return self.oracle.perceive()
