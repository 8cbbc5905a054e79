"""`cell replay run.mcap`: perception and the tree's decisions run again on a recording's frames.

The tool to check new KeypointNet weights on a real station's recordings before deploying them.
:func:`read_recording` reads what ``cell run --record FILE.mcap`` wrote (:mod:`cell.tools.recording`):
per perception the colour and depth frame, the camera's calibration and pose, the perception then and
the parameters the tree decided with. :func:`replay` runs a :class:`perception.pipeline.Perceiver`
on each frame and :func:`compare` says where it now differs from the recording: shoes detected,
their states and visible sides, the next step :func:`behaviours.decisions.decide` takes, and how
far each keypoint moved. Both decisions are made by today's decision code, so a difference is
perception's, not the planner's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from numpy.typing import NDArray

from behaviours.world_model import PackParams
from cell.tools import recording as rec
from domain.perceived import KEYPOINT_NAMES, PerceivedShoe, Perception
from hal.messages import CameraIntrinsics, MessageError, RgbdFrame

MCAP_MAGIC = b"\x89MCAP0\r\n"
NEEDED_TOPICS: tuple[str, ...] = (*rec.FRAME_TOPICS, rec.TREE_PARAMS)
"""Topics without which a recording cannot be replayed."""
MATCH_RADIUS_M = 0.08
"""A replayed shoe this close (table position) to a recorded one is taken for the same shoe."""
SAME_SHOE_M = 0.03
"""Two decisions move the same shoe when the shoes they name lie this close."""
DEFAULT_TOLERANCE_MM = 5.0
"""Keypoints that moved further than this from the recorded ones count as a difference."""


class RecordingError(ValueError):
    """A file that cannot be replayed: the message names the file and what is wrong with it."""


@dataclass(frozen=True)
class RecordedFrame:
    """One perception of the recording: its frame, where the camera was, what was perceived then."""

    pair: int
    frame: int
    log_time_ns: int
    rgbd: RgbdFrame
    world_T_camera: NDArray[np.float64]
    perception: Perception
    params: PackParams
    next_step: str | None = None
    """The skill the tree ran after this perception, as ``skill: result`` (None: none before the next one)."""


@dataclass(frozen=True)
class Recording:
    path: Path
    frames: tuple[RecordedFrame, ...]
    info: dict[str, Any] | None = None
    """/cell/info: the station's description, perception mode and weights, when recorded."""

    @property
    def pairs(self) -> int:
        return len({f.pair for f in self.frames})


@dataclass(frozen=True)
class FrameComparison:
    """How one replayed perception compares with the recorded one (``differences`` empty: it agrees)."""

    pair: int
    frame: int
    next_step: str | None
    differences: tuple[str, ...]
    recorded: dict[str, Any]
    replayed: dict[str, Any]
    keypoint_max_mm: float | None
    """The largest distance between matched keypoints visible in both (None: no shoe to compare)."""

    @property
    def agrees(self) -> bool:
        return not self.differences

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = rec.finite_or_none({"pair": self.pair, "frame": self.frame, "agrees": self.agrees,
                                   "differences": list(self.differences), "next_step_recorded": self.next_step,
                                   "keypoint_max_mm": self.keypoint_max_mm, "recorded": self.recorded,
                                   "replayed": self.replayed})
        return out


# ------------------------------------------------------------------------------ reading


class _JsonDecoderFactory(DecoderFactory):
    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def read_recording(path: str | Path) -> Recording:
    """The perceptions of an MCAP recording, in order; :class:`RecordingError` naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    with path.open("rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f"{path}: not an MCAP file (record one with `cell run --record FILE.mcap`)")
        stream.seek(0)
        try:
            return _read(path, stream)
        except McapError as exc:
            raise RecordingError(f"{path}: unreadable MCAP ({type(exc).__name__}: {exc}); cut short?") from None


def _read(path: Path, stream: Any) -> Recording:
    reader = make_reader(stream, decoder_factories=[ProtobufDecoderFactory(), _JsonDecoderFactory()])
    summary = reader.get_summary()
    topics = {c.topic for c in summary.channels.values()} if summary is not None else _topics_by_scan(reader)
    missing = [t for t in NEEDED_TOPICS if t not in topics]
    if missing:
        raise RecordingError(f"{path}: the recording has no {', '.join(missing)} topic{'s' if len(missing) > 1 else ''}"
                             " (a replay needs the camera frames, their perceptions and the tree's parameters, "
                             "as `cell run --record FILE.mcap` writes them)")
    stream.seek(0)
    reader = make_reader(stream, decoder_factories=[ProtobufDecoderFactory(), _JsonDecoderFactory()])
    frames: dict[int, dict[str, Any]] = {}  # by log time: a frame's messages share one
    params: dict[int, PackParams] = {}
    order: list[tuple[int, int, PackParams | None]] = []  # (log time, pair, params then)
    steps: list[tuple[int, int, str]] = []
    info = None
    wanted = [*rec.FRAME_TOPICS, rec.TREE_PARAMS, rec.SKILL_STEP, rec.CELL_INFO]
    for _, channel, message, decoded in reader.iter_decoded_messages(topics=wanted):
        topic, at = channel.topic, message.log_time
        try:
            if topic == rec.TREE_PARAMS:
                params[int(decoded["pair"])] = rec.params_from_json(decoded["params"])
            elif topic == rec.SKILL_STEP:
                steps.append((at, int(decoded["pair"]), f"{decoded['skill']}: {decoded['result']}"))
            elif topic == rec.CELL_INFO:
                info = dict(decoded)
            else:
                frames.setdefault(at, {})[topic] = decoded
                if topic == rec.PERCEPTION_RESULT:
                    pair = int(decoded["pair"])
                    order.append((at, pair, params.get(pair)))
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordingError(f"{path}: a {topic} message at log time {at} is malformed: {exc}") from None
    if not order:
        raise RecordingError(f"{path}: the recording holds no perception ({rec.PERCEPTION_RESULT} is empty)")
    result: list[RecordedFrame] = []
    for i, (at, pair, pair_params) in enumerate(order):
        if pair_params is None:
            raise RecordingError(f"{path}: the perception at log time {at} (pair {pair}) has no {rec.TREE_PARAMS} "
                                 "before it: the tree's parameters are unknown")
        until = order[i + 1][0] if i + 1 < len(order) and order[i + 1][1] == pair else None
        after = [s for t, p, s in steps if p == pair and t > at and (until is None or t < until)]
        result.append(_frame(path, at, frames[at], pair_params, after[0] if after else None))
    return Recording(path, tuple(result), info)


def _topics_by_scan(reader: Any) -> set[str]:
    """The topics of a recording without a summary section (a run that was killed): read them all."""
    return {channel.topic for _, channel, _ in reader.iter_messages(log_time_order=False)}


def _frame(path: Path, at: int, parts: dict[str, Any], params: PackParams, next_step: str | None) -> RecordedFrame:
    result = parts[rec.PERCEPTION_RESULT]
    which = f"the perception of pair {result.get('pair')} frame {result.get('frame')} (log time {at})"
    missing = [t for t in rec.FRAME_TOPICS if t not in parts]
    if missing:
        raise RecordingError(f"{path}: {which} has no {', '.join(missing)} message with it")
    try:
        calibration = parts[rec.CAMERA_CALIBRATION]
        k = list(calibration.K)
        intrinsics = CameraIntrinsics(int(calibration.width), int(calibration.height), k[0], k[4], k[2], k[5])
        color = _color(parts[rec.CAMERA_IMAGE])
        depth = _depth(parts[rec.CAMERA_DEPTH])
        rgbd = RgbdFrame(color, depth, intrinsics, float(result.get("frame_stamp") or 0.0), int(result.get("seq", 0)))
        pose = np.asarray(result["world_T_camera"], dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"world_T_camera is not a 4x4 pose: {result['world_T_camera']!r:.80}")
        perception = rec.perception_from_json(result)
    except (KeyError, TypeError, ValueError, IndexError, MessageError) as exc:
        raise RecordingError(f"{path}: {which} cannot be read back: {exc}") from None
    return RecordedFrame(int(result["pair"]), int(result["frame"]), at, rgbd, pose, perception, params, next_step)


def _color(image: Any) -> NDArray[np.uint8]:
    bgr = cv2.imdecode(np.frombuffer(image.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{rec.CAMERA_IMAGE}: the {image.format or 'compressed'} image does not decode")
    return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def _depth(image: Any) -> NDArray[np.uint16]:
    if image.encoding != "16UC1":
        raise ValueError(f"{rec.CAMERA_DEPTH}: expected a 16UC1 depth image, got {image.encoding!r}")
    width, height, step = int(image.width), int(image.height), int(image.step)
    if step < 2 * width or len(image.data) < step * height:
        raise ValueError(f"{rec.CAMERA_DEPTH}: {len(image.data)} bytes do not hold a {width}x{height} image")
    rows = np.frombuffer(image.data, dtype="<u2", count=step * height // 2).reshape(height, step // 2)
    return np.ascontiguousarray(rows[:, :width]).astype(np.uint16)


# ------------------------------------------------------------------------------ replaying


def replay(recording: Recording, perceive: Callable[[RecordedFrame], Perception],
           tolerance_mm: float = DEFAULT_TOLERANCE_MM) -> Iterator[FrameComparison]:
    """Each recorded frame perceived again by ``perceive`` and compared with the recording, in order."""
    for frame in recording.frames:
        yield compare(frame, perceive(frame), tolerance_mm)


class KeypointReplay:
    """KeypointNet perception (``weights``; None: the shipped ones) of a recorded frame, with its camera.

    ValueError or FileNotFoundError naming the weights file if it cannot be loaded.
    """

    def __init__(self, weights: str | Path | None = None) -> None:
        from perception.pipeline import KeypointModel

        self.model = KeypointModel(weights)
        self._perceivers: dict[tuple[Any, ...], Any] = {}

    def __call__(self, frame: RecordedFrame) -> Perception:
        from perception.pipeline import Perceiver

        k = frame.rgbd.intrinsics
        key = (k.width, k.height, k.fx, k.fy, k.cx, k.cy, frame.perception.table_z, frame.world_T_camera.tobytes())
        perceiver = self._perceivers.get(key)
        if perceiver is None:
            perceiver = self._perceivers[key] = Perceiver(intrinsics=k, world_T_camera=frame.world_T_camera,
                                                          table_z=frame.perception.table_z, model=self.model)
        result: Perception = perceiver.perceive(frame.rgbd)
        return result


# ------------------------------------------------------------------------------ comparing


def compare(frame: RecordedFrame, now: Perception, tolerance_mm: float = DEFAULT_TOLERANCE_MM) -> FrameComparison:
    """Where ``now`` differs from the recorded perception of ``frame``, in words (see module docstring)."""
    was = frame.perception
    differences: list[str] = []
    if was.ok != now.ok:
        differences.append(f"usable in the recording, not now: {'; '.join(now.problems)}" if was.ok else
                           f"unusable in the recording ({'; '.join(was.problems)}), usable now")
    counts_was, counts_now = (len(was.shoes), len(was.shoes_in_box)), (len(now.shoes), len(now.shoes_in_box))
    if counts_was != counts_now:
        differences.append(f"detected {counts_was[0]} on the table and {counts_was[1]} in the box in the recording, "
                           f"{counts_now[0]} and {counts_now[1]} now")
    if (was.box is None) != (now.box is None):
        differences.append("the box was found in the recording, not now" if was.box is not None
                           else "the box was not found in the recording, it is now")
    worst: float | None = None
    for old, new in _matched(was, now):
        if old is None and new is not None:
            differences.append(f"a {_label(new[1])} shoe {_where(new)} now that the recording did not have")
            continue
        if new is None and old is not None:
            differences.append(f"the {_label(old[1])} shoe {_where(old)} of the recording is not found now")
            continue
        assert old is not None and new is not None
        if _label(old[1]) != _label(new[1]) or old[0] != new[0]:
            differences.append(f"the shoe {_where(old)}: {_label(old[1])} on the {old[0]} in the recording, "
                               f"{_label(new[1])} on the {new[0]} now")
        name, distance = _keypoint_distance(old[1], new[1])
        if distance is not None:
            worst = distance if worst is None else max(worst, distance)
            if distance > tolerance_mm:
                differences.append(f"the shoe {_where(old)}: its {name} keypoint is {distance:.1f} mm from the "
                                   f"recorded one (tolerance {tolerance_mm:g} mm)")
    decided_was = rec.decision_to_json(was, frame.params)
    decided_now = rec.decision_to_json(now, frame.params)
    if decided_was["step"] != decided_now["step"]:
        differences.append(f"next step {_step(decided_was)} in the recording, {_step(decided_now)} now")
    elif decided_was["step"] is None and decided_was["why"] != decided_now["why"]:
        differences.append(f"no next step: {decided_was['why']} in the recording, {decided_now['why']} now")
    elif _other_shoe(decided_was["shoe_xy"], decided_now["shoe_xy"]):
        differences.append(f"next step {_step(decided_now)} on another shoe than in the recording")
    return FrameComparison(frame.pair, frame.frame, frame.next_step, tuple(differences),
                           _brief(was, decided_was), _brief(now, decided_now), worst)


Located = tuple[str, PerceivedShoe]
"""A perceived shoe and where it lies: ``table`` or ``box``."""


def _located(perception: Perception) -> list[Located]:
    return [("table", s) for s in perception.shoes] + [("box", s) for s in perception.shoes_in_box]


def _matched(was: Perception, now: Perception) -> list[tuple[Located | None, Located | None]]:
    """Recorded and replayed shoes paired by table position (nearest first), the rest alone."""
    old, new = _located(was), _located(now)
    pairs = sorted(((float(np.linalg.norm(a[1].position[:2] - b[1].position[:2])), i, j)
                    for i, a in enumerate(old) for j, b in enumerate(new)), key=lambda t: t[0])
    used_old: set[int] = set()
    used_new: set[int] = set()
    out: list[tuple[Located | None, Located | None]] = []
    for distance, i, j in pairs:
        if distance <= MATCH_RADIUS_M and i not in used_old and j not in used_new:
            used_old.add(i)
            used_new.add(j)
            out.append((old[i], new[j]))
    out += [(old[i], None) for i in range(len(old)) if i not in used_old]
    out += [(None, new[j]) for j in range(len(new)) if j not in used_new]
    return out


def _keypoint_distance(old: PerceivedShoe, new: PerceivedShoe) -> tuple[str, float | None]:
    """The keypoint (visible in both) that moved furthest and how far (mm); None when none is visible in both."""
    both = [i for i in range(len(KEYPOINT_NAMES)) if old.visible[i] and new.visible[i]]
    distances = {i: float(np.linalg.norm(old.keypoints[i] - new.keypoints[i])) * 1e3 for i in both}
    distances = {i: d for i, d in distances.items() if math.isfinite(d)}
    if not distances:
        return "", None
    i = max(distances, key=lambda n: distances[n])
    return KEYPOINT_NAMES[i], distances[i]


def _label(shoe: PerceivedShoe) -> str:
    return f"side-{shoe.visible_side}" if shoe.visible_side is not None else str(shoe.state)


def _where(located: Located) -> str:
    x, y = located[1].position[:2]
    return f"at ({x:.3f}, {y:.3f}) m"


def _step(decision: dict[str, Any]) -> str:
    return str(decision["step"]) if decision["step"] is not None else f"none ({decision['why']})"


def _other_shoe(a: list[float] | None, b: list[float] | None) -> bool:
    if a is None or b is None:
        return False
    return bool(np.hypot(a[0] - b[0], a[1] - b[1]) > SAME_SHOE_M)


def _brief(perception: Perception, decision: dict[str, Any]) -> dict[str, Any]:
    """What a person compares at a glance: the shoes (where, state), problems, the next step."""
    return {"table": [_label(s) for s in perception.shoes], "box": [_label(s) for s in perception.shoes_in_box],
            "box_found": perception.box is not None, "problems": list(perception.problems),
            "next_step": decision["step"], "why": decision["why"]}
