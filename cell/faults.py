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
from domain.perceived import Perception
from hal.interfaces import DeviceError
from hal.sim.faults import LINK_DROP_S, FaultActuator, MotionLog, RemoteFaults

__all__ = ["CATALOGUE", "LINK_DROP_S", "CameraCheckedOracle", "FaultInjector", "FaultRequest", "MotionLog",
           "parse_fault", "parse_faults"]

TRANSFER_SKILLS = frozenset({decisions.PLACE_FIRST, decisions.PLACE_SECOND, decisions.CONTACT_PLACE,
                             "pick_and_place_first", "pick_and_place_second"})
"""Skills that carry a shoe (tree step names and the planners' plan names, which differ for pick-and-place)."""
TOPPLE_SKILLS = frozenset(decisions.TOPPLING_SKILLS)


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
    FaultKind("contact_wrong", "a contact drop lands wrong (slippery box, bouncy sole)",
              frozenset({decisions.CONTACT_PLACE})),
    FaultKind("camera_lost", "the next frame is not delivered: the capture times out"),
    FaultKind("camera_black", "the next frame is black (camera covered, lights off)"),
    FaultKind("depth_holes", "the next frame's depth image is mostly holes"),
    FaultKind("camera_stall", "the next capture hangs for the caller's whole read timeout, then fails"),
    FaultKind("protective_stop", "the arm makes a protective stop half-way through a trajectory"),
    FaultKind("estop", "the arm makes an emergency stop half-way through a trajectory"),
    FaultKind("gripper_no_close", "the gripper does not close on the next close command: nothing is held"),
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
        self.actuator: Any = None
        self._pair = -1
        self._pending: list[FaultRequest] = []
        self._step = 0
        self._skill = ""
        self._station: Any = None
        self._after_skill: list[str] = []

    # ------------------------------------------------------------------------------ wiring

    def attach(self, station: Any) -> FaultInjector:
        """Wrap the station's skills (to count steps) and reach its simulator (ValueError if it cannot take them)."""
        actuator = _actuator(station, self.seed)
        zenoh_station = hasattr(station, "session")
        for request in self.requests:
            if CATALOGUE[request.name].needs_zenoh and not zenoh_station:
                raise ValueError(f"fault {request.name!r} needs the zenoh station (not --in-process)")
            if request.name in FLOODS:
                if getattr(station.config, "zenoh_config", None) is not None:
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
        return getattr(self.actuator, "motions", _NO_MOTIONS)

    @property
    def stops(self) -> list[tuple[str, float]]:
        return list(getattr(self.actuator, "stops", []))

    @property
    def delivered(self) -> list[str]:
        return list(getattr(self.actuator, "delivered", []))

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
            threading.Thread(target=FLOODS[name], args=(self._station,), name=name, daemon=True).start()
        else:
            self.actuator.fire(name)

    def on_skill_end(self) -> None:
        """Called once as each skill's execution ends: fire what waits for the end (camera_killed)."""
        due, self._after_skill = self._after_skill, []
        for name in due:
            self.actuator.fire(name)

    def kill(self) -> None:
        """The devices stop serving now (as ``device_killed`` does mid-motion)."""
        self.actuator.kill()

    def revive(self) -> None:
        """The devices are back (serving again / connected); the cell still waits for the operator."""
        self.actuator.revive()

    def reset_arm(self) -> None:
        """The operator's reset at the arm after a protective or emergency stop."""
        self.actuator.reset_arm()



def _malformed_flood(station: Any) -> None:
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


def _capture_flood(station: Any) -> None:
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
def _second_session(station: Any) -> Iterator[Any]:
    from hal.transport.config import loopback_config, open_session

    session = open_session(loopback_config(connect=list(station.config.connect)))
    try:
        yield session
    finally:
        session.close()  # type: ignore[no-untyped-call]


FLOODS: dict[str, Callable[[Any], None]] = {"malformed_flood": _malformed_flood, "capture_flood": _capture_flood}
"""Faults acted out by a second zenoh session of the controller's process, on a thread of their own."""

_NO_MOTIONS = MotionLog()


def _actuator(station: Any, seed: int) -> Any:
    """Where the faults are acted out: the simulator in this process, or a remote one over sim/fault."""
    host = getattr(station, "host", None)
    if host is not None:  # embedded ZenohStation: SimulatedCell served in this process
        serving = station._host_servers
        heartbeat = getattr(station.arm, "heartbeat", None)
        return FaultActuator(host.world, host.station, serving, seed=seed, heartbeat=heartbeat).attach()
    if hasattr(station, "station") and hasattr(station, "world"):  # DirectStation
        return FaultActuator(station.world, station.station, None, seed=seed).attach()
    config = getattr(station, "config", None)
    if config is not None and config.simulated and hasattr(station, "session"):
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

    def __init__(self, skills: Any, injector: FaultInjector) -> None:
        self._skills, self._injector = skills, injector

    def start(self, plan: Any) -> Any:
        self._injector.on_skill_start(str(plan.skill))
        return _WatchedExecution(self._skills.start(plan), self._injector.on_skill_end)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._skills, name)


class _WatchedExecution:
    """A running skill that tells ``on_end`` once, the first time its poll returns a result."""

    def __init__(self, execution: Any, on_end: Callable[[], None]) -> None:
        self._execution, self._on_end, self._ended = execution, on_end, False

    def poll(self) -> Any:
        result = self._execution.poll()
        if result is not None and not self._ended:
            self._ended = True
            self._on_end()
        return result

    def __getattr__(self, name: str) -> Any:
        return getattr(self._execution, name)


class CameraCheckedOracle:
    """Oracle perception that first captures a frame through the camera and rejects an unusable one.

    Ground truth needs no picture, so plain oracle perception never sees a camera fault. This source
    does what the KeypointNet pipeline does first (perception/pipeline.py): a capture error or a black
    or hole-ridden frame gives a Perception with ``problems`` instead of ground truth.
    """

    def __init__(self, camera: Any, oracle: Any, read_timeout_s: float = 5.0) -> None:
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
        result: Perception = self.oracle.perceive()
        return result
