"""Message types that cross the device boundary, validated on construction, with their JSON wire form.

Every control and state payload is a JSON object whose ``"schema"`` names type and version
(``"shoepack.arm_state/1"``). Decoding checks the schema first, then every field, and raises
:class:`MessageError` with a text that names the field and the problem, so a device can answer a
malformed request with ``{"ok": false, "error": ...}`` and keep serving.

Images are the exception: an :class:`RgbdFrame` travels as raw bytes with a JSON header
(:func:`encode_frame` / :func:`decode_frame`).
"""

from __future__ import annotations

import json
import math
import numbers
import struct
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

CAPTURE_SCHEMA = "shoepack.camera_capture/1"
"""Optional payload of ``camera/capture``: ``{"schema": ..., "valid_for_s": s}`` (how long its sender waits)."""
N_JOINTS = 6
MAX_PAYLOAD_BYTES = 1_000_000
"""Largest JSON control payload a device accepts; bigger requests are refused unread."""
MAX_TRAJECTORY_POINTS = 20_000


class MessageError(ValueError):
    """A payload that is not a valid message; the text names the field and the problem."""


# --------------------------------------------------------------------------------------------- helpers


def _finite_vector(name: str, values: Any, length: int) -> tuple[float, ...]:
    if isinstance(values, np.ndarray) and values.dtype.kind == "f" and values.shape == (length,):
        if not np.all(np.isfinite(values)):
            i = int(np.flatnonzero(~np.isfinite(values))[0])
            raise MessageError(f"{name}[{i}]: value {values[i]} is not finite")
        return tuple(float(v) for v in values)
    if isinstance(values, (str, bytes, dict)) or not isinstance(values, (list, tuple, np.ndarray)):
        raise MessageError(f"{name}: expected a list of {length} numbers, got {values!r:.80}")
    if len(values) != length:
        raise MessageError(f"{name}: expected {length} values, got {len(values)}")
    return tuple(_finite_number(f"{name}[{i}]", v) for i, v in enumerate(values))


def _finite_number(name: str, value: Any) -> float:
    """A finite real number: true/false and numeric text are wrong types, not numbers."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise MessageError(f"{name}: expected a number, got {value!r:.80}")
    try:
        number = float(value)
    except OverflowError:
        raise MessageError(f"{name}: {value!r:.40}... is too large to be a number") from None
    if not math.isfinite(number):
        raise MessageError(f"{name}: value {number} is not finite")
    return number


def _positive_seconds(name: str, value: Any) -> float:
    seconds = _finite_number(name, value)
    if seconds <= 0:
        raise MessageError(f"{name}: {seconds} is not a positive time")
    return seconds


MAX_INTEGER_DIGITS = 32
"""Longest integer literal a payload may hold (longer ones are refused before they are converted)."""


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise MessageError(f"an integer of {len(text.lstrip('-'))} digits (at most {MAX_INTEGER_DIGITS})")
    return int(text)


def _no_constant(text: str) -> float:
    raise MessageError(f"{text} is not a JSON number")


def parse_payload(payload: bytes | str, expected_schema: str) -> dict[str, Any]:
    """Parse a JSON control payload and check its schema; the message names what is wrong."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise MessageError(f"payload of {len(payload)} bytes exceeds the limit of {MAX_PAYLOAD_BYTES}")
    try:
        obj = json.loads(payload, parse_int=_bounded_int, parse_constant=_no_constant)
    except MessageError as exc:
        raise MessageError(f"payload refused: {exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MessageError(f"payload is not valid JSON: {exc}") from exc
    except RecursionError:
        raise MessageError("payload refused: its arrays or objects are nested too deep") from None
    if not isinstance(obj, dict):
        raise MessageError(f"payload must be a JSON object, got {type(obj).__name__}")
    schema = obj.get("schema")
    if schema is None:
        raise MessageError(f"payload has no 'schema' field (expected {expected_schema!r})")
    if schema != expected_schema:
        name, _, _ = expected_schema.partition("/")
        if isinstance(schema, str) and schema.partition("/")[0] == name:
            raise MessageError(f"unsupported schema version {schema!r}; this device speaks {expected_schema!r}")
        raise MessageError(f"wrong schema {schema!r}; expected {expected_schema!r}")
    return obj


def capture_validity(payload: bytes) -> float | None:
    """The ``valid_for_s`` of a ``camera/capture`` request (None: an empty request, valid until served).

    MessageError names what is wrong with a payload that is not a capture request.
    """
    if not payload:
        return None
    obj = parse_payload(payload, CAPTURE_SCHEMA)
    if obj.get("valid_for_s") is None:
        return None
    return _positive_seconds("valid_for_s", obj["valid_for_s"])


def dumps(obj: dict[str, Any]) -> bytes:
    """Compact JSON bytes of a message dictionary."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def error_reply(error: str) -> bytes:
    """The error reply every device gives to a refused request."""
    return dumps({"schema": "shoepack.reply/1", "ok": False, "error": error})


def ok_reply(**fields: Any) -> bytes:
    """A success reply with extra fields."""
    return dumps({"schema": "shoepack.reply/1", "ok": True, **fields})


# ---------------------------------------------------------------------------------------------- arm


class ArmMode(StrEnum):
    """What the arm is doing; ``mode`` in ``arm/state``."""

    IDLE = "idle"
    MOVING = "moving"
    STOPPED = "stopped"  # arm/stop was honoured; ready again on the next execute
    PROTECTIVE_STOP = "protective_stop"  # needs an explicit reset
    EMERGENCY_STOP = "emergency_stop"  # needs an explicit reset
    FAULT = "fault"


NEEDS_RESET: frozenset[ArmMode] = frozenset({ArmMode.PROTECTIVE_STOP, ArmMode.EMERGENCY_STOP, ArmMode.FAULT})
"""Modes in which the arm refuses every motion until it is reset (:meth:`hal.interfaces.Arm.reset`)."""


@dataclass(frozen=True)
class JointState:
    """Joint positions (rad) and velocities (rad/s) at a stamp (s, device clock), with the arm mode.

    A real arm adds what its controller measures: ``wrench``, the TCP force and torque (N, N m; fx,
    fy, fz, tx, ty, tz in the base frame, UR's ``actual_TCP_force``), and ``safety_bits``, the robot's
    safety status bits (UR's ``safety_status_bits``). Both are optional in the schema. The simulated arm
    reports a wrench of the held shoe's weight alone (fz = -m g; zero with nothing held: contact forces
    come in ``contact_force_n``) and no safety bits.

    ``contact_force_n``, in the state that ends a motion (the ``arm/execute`` reply) only: the largest
    force the flange felt during that motion beyond what it felt when the motion began (N; 0.0: it
    touched nothing). Skills check with it that the finger touched the shoe where planned. None
    where the arm does not measure it (the simulated arm while it carries a shoe).
    """

    q: tuple[float, ...]
    qd: tuple[float, ...] = (0.0,) * N_JOINTS
    mode: ArmMode = ArmMode.IDLE
    stamp: float = 0.0
    wrench: tuple[float, ...] | None = None
    safety_bits: int | None = None
    contact_force_n: float | None = None

    SCHEMA = "shoepack.arm_state/1"

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", _finite_vector("q", self.q, N_JOINTS))
        object.__setattr__(self, "qd", _finite_vector("qd", self.qd, N_JOINTS))
        object.__setattr__(self, "mode", ArmMode(self.mode))
        object.__setattr__(self, "stamp", _finite_number("stamp", self.stamp))
        if self.wrench is not None:
            object.__setattr__(self, "wrench", _finite_vector("wrench", self.wrench, 6))
        if self.safety_bits is not None and (isinstance(self.safety_bits, bool) or not isinstance(self.safety_bits, int)
                                             or self.safety_bits < 0):
            raise MessageError(f"safety_bits: expected a non-negative integer, got {self.safety_bits!r}")
        if self.contact_force_n is not None:
            force = _finite_number("contact_force_n", self.contact_force_n)
            if force < 0:
                raise MessageError(f"contact_force_n: expected a force magnitude >= 0 N, got {force}")
            object.__setattr__(self, "contact_force_n", force)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"schema": self.SCHEMA, "q": list(self.q), "qd": list(self.qd), "mode": str(self.mode),
                               "stamp": self.stamp}
        if self.wrench is not None:
            out["wrench"] = list(self.wrench)
        if self.safety_bits is not None:
            out["safety_bits"] = self.safety_bits
        if self.contact_force_n is not None:
            out["contact_force_n"] = self.contact_force_n
        return out

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> JointState:
        try:
            mode = ArmMode(obj.get("mode", "idle"))
        except ValueError as exc:
            raise MessageError(f"mode: unknown arm mode {obj.get('mode')!r}") from exc
        return cls(q=obj.get("q"), qd=obj.get("qd", (0.0,) * N_JOINTS), mode=mode,  # type: ignore[arg-type]
                   stamp=obj.get("stamp", 0.0), wrench=obj.get("wrench"), safety_bits=obj.get("safety_bits"),
                   contact_force_n=obj.get("contact_force_n"))


@dataclass(frozen=True)
class TrajectoryPoint:
    """One waypoint: time from the trajectory start (s), positions (rad), optional velocities (rad/s)."""

    t: float
    q: tuple[float, ...]
    qd: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", _finite_number("t", self.t))
        object.__setattr__(self, "q", _finite_vector("q", self.q, N_JOINTS))
        if self.qd is not None:
            object.__setattr__(self, "qd", _finite_vector("qd", self.qd, N_JOINTS))


@dataclass(frozen=True)
class JointTrajectory:
    """A timed joint path; the first point is at t=0 and at the arm's current position.

    Construction checks only the message itself (finite numbers, six joints, strictly increasing
    times, at least one point). Limits are the device's business: see :mod:`hal.robot`.
    """

    points: tuple[TrajectoryPoint, ...]

    SCHEMA = "shoepack.joint_trajectory/1"

    def __post_init__(self) -> None:
        pts = tuple(self.points)
        if not pts:
            raise MessageError("points: the trajectory is empty")
        if len(pts) > MAX_TRAJECTORY_POINTS:
            raise MessageError(f"points: {len(pts)} points exceed the limit of {MAX_TRAJECTORY_POINTS}")
        if abs(pts[0].t) > 1e-9:
            raise MessageError(f"points[0].t: the first point must be at t=0, got {pts[0].t}")
        for i in range(1, len(pts)):
            if pts[i].t <= pts[i - 1].t:
                raise MessageError(
                    f"points[{i}].t: times must increase strictly ({pts[i - 1].t} then {pts[i].t})")
        object.__setattr__(self, "points", pts)

    @property
    def duration(self) -> float:
        return self.points[-1].t

    def times(self) -> NDArray[np.float64]:
        return np.array([p.t for p in self.points])

    def positions(self) -> NDArray[np.float64]:
        return np.array([p.q for p in self.points])

    @classmethod
    def from_arrays(cls, t: NDArray[np.float64], q: NDArray[np.float64],
                    qd: NDArray[np.float64] | None = None) -> JointTrajectory:
        """Build from sampled arrays (t: N, q: Nx6, qd: Nx6)."""
        return cls(tuple(
            TrajectoryPoint(float(t[i]), tuple(q[i]), None if qd is None else tuple(qd[i]))
            for i in range(len(t))))

    def to_json(self) -> dict[str, Any]:
        pts: list[dict[str, Any]] = []
        for p in self.points:
            d: dict[str, Any] = {"t": p.t, "q": list(p.q)}
            if p.qd is not None:
                d["qd"] = list(p.qd)
            pts.append(d)
        return {"schema": self.SCHEMA, "points": pts}

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> JointTrajectory:
        raw = obj.get("points")
        if not isinstance(raw, list):
            raise MessageError("points: expected a list of {t, q, qd?} objects")
        pts = []
        for i, p in enumerate(raw):
            if not isinstance(p, dict):
                raise MessageError(f"points[{i}]: expected an object with t and q")
            try:
                pts.append(TrajectoryPoint(p.get("t"), p.get("q"), p.get("qd")))  # type: ignore[arg-type]
            except MessageError as exc:
                raise MessageError(f"points[{i}].{exc}") from exc
        return cls(tuple(pts))


# ------------------------------------------------------------------------------------------ gripper


@dataclass(frozen=True)
class GripperCommand:
    """Close (grasp) or open (release) the soft gripper; ``pressure`` 0..1 of the supply (1 = full).

    ``valid_for_s`` (optional): how long the sender waits for the reply. A device that could only start
    the command later (others queued before it) drops it instead of moving for a caller that gave up.
    """

    close: bool
    pressure: float = 1.0
    valid_for_s: float | None = None

    SCHEMA = "shoepack.gripper_command/1"

    def __post_init__(self) -> None:
        if not isinstance(self.close, bool):
            raise MessageError(f"close: expected true or false, got {self.close!r:.40}")
        p = _finite_number("pressure", self.pressure)
        if not 0.0 <= p <= 1.0:
            raise MessageError(f"pressure: {p} is outside 0..1")
        object.__setattr__(self, "pressure", p)
        if self.valid_for_s is not None:
            object.__setattr__(self, "valid_for_s", _positive_seconds("valid_for_s", self.valid_for_s))

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"schema": self.SCHEMA, "close": self.close, "pressure": self.pressure}
        if self.valid_for_s is not None:
            out["valid_for_s"] = self.valid_for_s
        return out

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> GripperCommand:
        return cls(close=obj.get("close"), pressure=obj.get("pressure", 1.0),  # type: ignore[arg-type]
                   valid_for_s=obj.get("valid_for_s"))


@dataclass(frozen=True)
class GripperState:
    """Whether the fingers are closed, whether something is held, and the stamp (s, device clock)."""

    closed: bool
    holding: bool = False
    stamp: float = 0.0

    SCHEMA = "shoepack.gripper_state/1"

    def to_json(self) -> dict[str, Any]:
        return {"schema": self.SCHEMA, "closed": self.closed, "holding": self.holding, "stamp": self.stamp}

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> GripperState:
        return cls(closed=bool(obj.get("closed")), holding=bool(obj.get("holding", False)),
                   stamp=_finite_number("stamp", obj.get("stamp", 0.0)))


# ------------------------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for an image of width x height."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int) or v <= 0:
                raise MessageError(f"{name}: expected a positive integer, got {v!r}")
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, _finite_number(name, getattr(self, name)))
        if self.fx <= 0 or self.fy <= 0:
            raise MessageError("fx, fy: focal lengths must be positive")

    def matrix(self) -> NDArray[np.float64]:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_json(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy,
                "cx": self.cx, "cy": self.cy}

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> CameraIntrinsics:
        return cls(int(obj["width"]), int(obj["height"]), obj["fx"], obj["fy"], obj["cx"], obj["cy"])


D415_COLOR_640x480 = CameraIntrinsics(640, 480, fx=615.0, fy=615.0, cx=320.0, cy=240.0)
"""Nominal D415 colour intrinsics at 640x480 (about 65 x 50 degrees field of view)."""


@dataclass(frozen=True)
class CameraInfo:
    """What a camera serves: intrinsics, depth scale (m per depth unit) and its name."""

    intrinsics: CameraIntrinsics
    depth_scale: float = 0.001
    name: str = "d415"

    SCHEMA = "shoepack.camera_info/1"

    def to_json(self) -> dict[str, Any]:
        return {"schema": self.SCHEMA, "intrinsics": self.intrinsics.to_json(),
                "depth_scale": self.depth_scale, "name": self.name}

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> CameraInfo:
        return cls(CameraIntrinsics.from_json(obj["intrinsics"]), float(obj.get("depth_scale", 0.001)),
                   str(obj.get("name", "d415")))


def _describe_array(value: object) -> str:
    """An image that is not what a frame needs, for the error: its shape and dtype, or what it is instead."""
    if isinstance(value, np.ndarray):
        return f"shape {value.shape}, dtype {value.dtype}"
    return f"{type(value).__name__} {value!r:.60}"


@dataclass(frozen=True)
class RgbdFrame:
    """One aligned RGB-D frame: colour HxWx3 uint8 (RGB), depth HxW uint16 in mm (0 = no reading)."""

    color: NDArray[np.uint8]
    depth: NDArray[np.uint16]
    intrinsics: CameraIntrinsics
    stamp: float = 0.0
    seq: int = 0

    def __post_init__(self) -> None:
        c, d = self.color, self.depth
        if not isinstance(c, np.ndarray) or c.dtype != np.uint8 or c.ndim != 3 or c.shape[2] != 3:
            raise MessageError(f"color: expected an HxWx3 uint8 array, got {_describe_array(c)}")
        if not isinstance(d, np.ndarray) or d.dtype != np.uint16 or d.ndim != 2:
            raise MessageError(f"depth: expected an HxW uint16 array, got {_describe_array(d)}")
        if c.shape[:2] != d.shape:
            raise MessageError(f"color {c.shape[:2]} and depth {d.shape} are not aligned")
        if (self.intrinsics.height, self.intrinsics.width) != d.shape:
            raise MessageError(
                f"intrinsics are for {self.intrinsics.width}x{self.intrinsics.height}, image is "
                f"{d.shape[1]}x{d.shape[0]}")


FRAME_SCHEMA = "shoepack.rgbd_frame/1"


def encode_frame(frame: RgbdFrame) -> bytes:
    """Header length (4 bytes, little endian) + JSON header + colour bytes + depth bytes."""
    header = dumps({"schema": FRAME_SCHEMA, "height": frame.depth.shape[0], "width": frame.depth.shape[1],
                    "color": "rgb8", "depth": "uint16_mm", "intrinsics": frame.intrinsics.to_json(),
                    "stamp": frame.stamp, "seq": frame.seq})
    return b"".join((struct.pack("<I", len(header)), header,
                     np.ascontiguousarray(frame.color).tobytes(),
                     np.ascontiguousarray(frame.depth).astype("<u2").tobytes()))


def decode_frame(data: bytes) -> RgbdFrame:
    """Inverse of :func:`encode_frame`; raises :class:`MessageError` on a truncated or foreign buffer."""
    if len(data) < 4:
        raise MessageError("frame: buffer too short for a header")
    (n,) = struct.unpack_from("<I", data)
    if n > len(data) - 4:
        raise MessageError("frame: header length exceeds the buffer")
    header = parse_payload(data[4:4 + n], FRAME_SCHEMA)
    h, w = int(header["height"]), int(header["width"])
    body = memoryview(data)[4 + n:]
    if len(body) != h * w * 5:
        raise MessageError(f"frame: expected {h * w * 5} image bytes for {w}x{h}, got {len(body)}")
    color = np.frombuffer(body[:h * w * 3], dtype=np.uint8).reshape(h, w, 3)
    depth = np.frombuffer(body[h * w * 3:], dtype="<u2").astype(np.uint16).reshape(h, w)
    return RgbdFrame(color, depth, CameraIntrinsics.from_json(header["intrinsics"]),
                     float(header.get("stamp", 0.0)), int(header.get("seq", 0)))


@dataclass
class Reply:
    """A device's answer to a command: ``ok`` and, when refused, the ``error`` text."""

    ok: bool
    error: str | None = None
    fields: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_bytes(cls, data: bytes) -> Reply:
        try:
            obj = json.loads(data)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            return cls(False, f"reply is not valid JSON: {exc}")
        if not isinstance(obj, dict) or "ok" not in obj:
            return cls(False, "reply has no 'ok' field")
        rest = {k: v for k, v in obj.items() if k not in ("ok", "error", "schema")}
        return cls(bool(obj["ok"]), obj.get("error"), rest)
