"""`cell run --record run.mcap` and `--foxglove HOST:PORT`: what the cell did, as Foxglove reads it.

:class:`FoxgloveObserver` turns the runtime's events into messages on the topics of
:mod:`cell.tools.recording` (camera images, keypoint overlays, the perception and the tree's
decision, arm joint states and transforms, tree status, PackML, skill steps, pair summaries) on one
``foxglove.Context``. Its two sinks differ only in where that context goes:
:class:`McapRecorder` writes an MCAP file, :class:`LiveView` serves Foxglove's WebSocket protocol on
loopback. Each has a context of its own: the SDK's default context sends every channel to every sink.

The runtime hands an observer no arm samples, so :meth:`FoxgloveObserver.follow_arm` samples the
arm on a thread of its own (``ARM_RATE_HZ``) until :meth:`close`. A failing sink (a full disk) raises
from the event; :class:`cell.runtime.observers.Observers` logs it and the pair goes on. The sampler
thread logs its own failures once and keeps the arm untouched: it only reads the arm's state.
docs/recording.md lists every topic and field.
"""

from __future__ import annotations

import ipaddress
import json
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import foxglove
import numpy as np
import pinocchio as pin
import py_trees
from foxglove.channels import (
    CameraCalibrationChannel,
    CompressedImageChannel,
    FrameTransformsChannel,
    ImageAnnotationsChannel,
    JointStatesChannel,
    RawImageChannel,
)
from foxglove.messages import (
    CameraCalibration,
    CompressedImage,
    FrameTransform,
    FrameTransforms,
    JointState,
    JointStates,
    Quaternion,
    RawImage,
    Timestamp,
    Vector3,
)
from numpy.typing import NDArray

from behaviours import world_model as wm
from cell.runtime.observers import PairObserver
from cell.tools import recording as rec
from cell.tools.arm_sampler import ArmSampler, ArmStateReader
from cell.tools.mcap_overlay import image_annotations
from cell.tools.tree_status import TREE_PERIOD_S, TreeChanges, tree_status
from hal.robot import RobotDescription, default_robot

if TYPE_CHECKING:
    from behaviours.world_model import PackParams, StepRecord
    from cell.runtime.packml import Transition
    from domain.perceived import Perception
    from hal.messages import JointState as ArmJointState
    from hal.messages import RgbdFrame
    from skills.plan import MotionPlan

ARM_RATE_HZ = 50.0
"""How often the arm's state is sampled into /arm/joint_states and /tf while recording."""
SAMPLER_JOIN_S = 2.0
"""How long close() waits for the sampler thread (it waits at most one read of the arm's state)."""
PNG_COMPRESSION = 1
"""cv2 PNG level: fast; the MCAP chunks are compressed again anyway."""
DEFAULT_FOXGLOVE_PORT = 8765


def _json_channel(topic: str, schema: str, title: str, context: foxglove.Context) -> foxglove.Channel:
    body = json.dumps({"title": schema, "description": title, "type": "object"}).encode()
    return foxglove.Channel(topic, schema=foxglove.Schema(name=schema, encoding="jsonschema", data=body),
                            message_encoding="json", context=context)


def _stamp(ns: int) -> Timestamp:
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _transform(ns: int, parent: str, child: str, pose: NDArray[np.float64]) -> FrameTransform:
    q = pin.Quaternion(np.asarray(pose[:3, :3], dtype=float))
    t = pose[:3, 3]
    return FrameTransform(timestamp=_stamp(ns), parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                          rotation=Quaternion(x=float(q.x), y=float(q.y), z=float(q.z), w=float(q.w)))


class FoxgloveObserver(PairObserver):
    """Writes the pair's events on the recording's topics in ``context`` (see module docstring).

    ``robot`` gives the forward kinematics of the /tf frames (default: the shared UR5e description).
    Thread-safe: events come from the pair loop, the perception worker, the PackML machine and the
    arm sampler.
    """

    def __init__(self, context: foxglove.Context, *, robot: RobotDescription | None = None,
                 arm_rate_hz: float = ARM_RATE_HZ, tree_period_s: float = TREE_PERIOD_S) -> None:
        if not arm_rate_hz > 0:
            raise ValueError(f"arm_rate_hz must be positive, got {arm_rate_hz}")
        self.context = context
        self.robot = robot
        self.arm_rate_hz = arm_rate_hz
        self.counts: dict[str, int] = {}
        """Messages written per topic (what written() reports; tests compare it with the file)."""
        self._lock = threading.Lock()
        self._pair = 0
        self._frames = 0
        self._steps = 0
        self._last_ns = 0
        self._params_sent: tuple[int, dict[str, Any]] | None = None
        self._tree = TreeChanges(tree_period_s)
        self._world_T_camera: NDArray[np.float64] | None = None
        self._sampler: ArmSampler | None = None
        self._joint_names: tuple[str, ...] = ()
        self._closed = False
        c = context
        self._image = CompressedImageChannel(rec.CAMERA_IMAGE, context=c)
        self._depth = RawImageChannel(rec.CAMERA_DEPTH, context=c)
        self._calibration = CameraCalibrationChannel(rec.CAMERA_CALIBRATION, context=c)
        self._annotations = ImageAnnotationsChannel(rec.PERCEPTION_ANNOTATIONS, context=c)
        self._joints = JointStatesChannel(rec.ARM_JOINT_STATES, context=c)
        self._tf = FrameTransformsChannel(rec.TRANSFORMS, context=c)
        self._json = {
            rec.PERCEPTION_RESULT: _json_channel(rec.PERCEPTION_RESULT, rec.PERCEPTION_SCHEMA,
                                                 "a perception of the scene and the tree's decision on it", c),
            rec.ARM_STATE: _json_channel(rec.ARM_STATE, "shoepack.arm_state/1", "the arm's sampled state", c),
            rec.TREE_STATUS: _json_channel(rec.TREE_STATUS, "shoepack.tree_status/1", "every node's status", c),
            rec.TREE_PARAMS: _json_channel(rec.TREE_PARAMS, rec.PARAMS_SCHEMA, "the tree's parameters", c),
            rec.PACKML_STATE: _json_channel(rec.PACKML_STATE, "shoepack.packml_transition/1",
                                            "a state change of the cell", c),
            rec.SKILL_PLAN: _json_channel(rec.SKILL_PLAN, "shoepack.skill_plan/1", "a plan a skill is about to run", c),
            rec.SKILL_STEP: _json_channel(rec.SKILL_STEP, "shoepack.skill_step/1", "a skill that ended", c),
            rec.PAIR_SUMMARY: _json_channel(rec.PAIR_SUMMARY, "shoepack.pair_summary/1", "a pair's summary", c),
            rec.CELL_INFO: _json_channel(rec.CELL_INFO, "shoepack.cell_info/1", "the station recorded", c),
        }

    # ------------------------------------------------------------------------------ plumbing

    def _now_ns(self) -> int:
        """Wall-clock log time, strictly increasing (a frame's messages share one: that links them)."""
        with self._lock:
            ns = max(time.time_ns(), self._last_ns + 1)
            self._last_ns = ns
            return ns

    def _count(self, topic: str) -> None:
        with self._lock:
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def _log_json(self, topic: str, obj: dict[str, Any], ns: int | None = None) -> None:
        if self._closed:
            return
        data = json.dumps(rec.finite_or_none(obj), allow_nan=False).encode()
        self._json[topic].log(data, log_time=self._now_ns() if ns is None else ns)
        self._count(topic)

    # ------------------------------------------------------------------------------ the station

    def follow_arm(self, arm: ArmStateReader, world_T_camera: NDArray[np.float64] | None = None,
                   info: dict[str, Any] | None = None) -> None:
        """Start sampling ``arm`` (joint states, /tf) until close(); ``world_T_camera`` adds base -> camera.

        ``info`` (the station's description, perception mode, weights) goes to /cell/info once.
        """
        if world_T_camera is not None:
            self._world_T_camera = np.asarray(world_T_camera, dtype=float)
        if info is not None:
            self._log_json(rec.CELL_INFO, {"schema": "shoepack.cell_info/1", **info})
        if self._sampler is None and not self._closed:
            robot = self.robot or default_robot()
            self._joint_names = robot.joint_names
            self._sampler = ArmSampler(arm, self._arm_sample, 1.0 / self.arm_rate_hz, robot)
            self._sampler.start()

    def _arm_sample(self, state: ArmJointState, flange: NDArray[np.float64], tcp_offset: float) -> None:
        if self._closed:
            return
        ns = self._now_ns()
        self._joints.log(JointStates(timestamp=_stamp(ns), joints=[
            JointState(name=name, position=q, velocity=qd)
            for name, q, qd in zip(self._joint_names, state.q, state.qd, strict=True)]), log_time=ns)
        self._count(rec.ARM_JOINT_STATES)
        self._log_json(rec.ARM_STATE, state.to_json(), ns)
        flange_T_tcp = np.eye(4)
        flange_T_tcp[2, 3] = tcp_offset
        transforms = [_transform(ns, rec.BASE_FRAME, rec.FLANGE_FRAME, flange),
                      _transform(ns, rec.FLANGE_FRAME, rec.TCP_FRAME, flange_T_tcp)]
        if self._world_T_camera is not None:
            transforms.append(_transform(ns, rec.BASE_FRAME, rec.CAMERA_FRAME, self._world_T_camera))
        self._tf.log(FrameTransforms(transforms=transforms), log_time=ns)
        self._count(rec.TRANSFORMS)

    # ------------------------------------------------------------------------------ events

    def start_pair(self, index: int) -> object:
        with self._lock:  # pairs are numbered from 1, as `cell run` prints them (0: before the first pair)
            self._pair, self._frames, self._steps = index + 1, 0, 0
        return None

    def frame(self, frame: RgbdFrame, perception: Perception, world_T_camera: NDArray[np.float64]) -> object:
        """One perception: its colour and depth image, calibration, overlay, and the perception as data."""
        if self._closed:
            return None
        pose = np.asarray(world_T_camera, dtype=float)
        self._world_T_camera = pose
        with self._lock:
            self._frames += 1
            index, pair = self._frames, self._pair
        params = _tree_params()
        if params is not None:
            self._send_params(pair, params)
        ns = self._now_ns()
        stamp = _stamp(ns)
        ok, png = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(frame.color), cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
        if not ok:
            raise ValueError("the colour frame could not be encoded as PNG")
        self._image.log(CompressedImage(timestamp=stamp, frame_id=rec.CAMERA_FRAME, data=png.tobytes(),
                                        format="png"), log_time=ns)
        depth = np.ascontiguousarray(frame.depth).astype("<u2")
        height, width = depth.shape
        self._depth.log(RawImage(timestamp=stamp, frame_id=rec.CAMERA_FRAME, width=width, height=height,
                                 encoding="16UC1", step=2 * width, data=depth.tobytes()), log_time=ns)
        k = frame.intrinsics
        self._calibration.log(CameraCalibration(
            timestamp=stamp, frame_id=rec.CAMERA_FRAME, width=k.width, height=k.height, distortion_model="plumb_bob",
            D=[0.0] * 5, K=[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0], R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            P=[k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]), log_time=ns)
        self._annotations.log(image_annotations(frame, perception, pose, stamp), log_time=ns)
        for topic in (rec.CAMERA_IMAGE, rec.CAMERA_DEPTH, rec.CAMERA_CALIBRATION, rec.PERCEPTION_ANNOTATIONS):
            self._count(topic)
        result = {"schema": rec.PERCEPTION_SCHEMA, "pair": pair, "frame": index, "seq": frame.seq,
                  "frame_stamp": frame.stamp, "world_T_camera": pose.tolist(), **rec.perception_to_json(perception),
                  "decision": None if params is None else rec.decision_to_json(perception, params)}
        self._log_json(rec.PERCEPTION_RESULT, result, ns)
        return None

    def _send_params(self, pair: int, params: PackParams) -> None:
        """/tree/params once per pair (and again if the tree's parameters change within it)."""
        body = params.to_json()
        with self._lock:
            if self._params_sent == (pair, body):
                return
            self._params_sent = (pair, body)
        self._log_json(rec.TREE_PARAMS, {"schema": rec.PARAMS_SCHEMA, "pair": pair, "params": body})

    def tick(self, root: py_trees.behaviour.Behaviour) -> object:
        """The tree's statuses when they changed, at most every ``tree_period_s``, always at the pair's end."""
        with self._lock:
            if not self._tree.due(root):
                return None
        self._log_json(rec.TREE_STATUS, {**tree_status(root), "pair": self._pair, "label": None})
        return None

    def tree(self, root: py_trees.behaviour.Behaviour, label: str) -> object:
        with self._lock:
            self._tree.sent(root)
        self._log_json(rec.TREE_STATUS, {**tree_status(root), "pair": self._pair, "label": label})
        return None

    def plan(self, plan: MotionPlan) -> object:
        self._log_json(rec.SKILL_PLAN, {"schema": "shoepack.skill_plan/1", "pair": self._pair,
                                        "step": self._steps + 1, **plan.to_json()})
        return None

    def step(self, record: StepRecord) -> object:
        with self._lock:
            self._steps += 1
            index = self._steps
        self._log_json(rec.SKILL_STEP, {"schema": "shoepack.skill_step/1", "pair": self._pair, "step": index,
                                        "robot_time_s": record.robot_time_s, **record.to_json()})
        return None

    def summary(self, summary: dict[str, Any]) -> object:
        self._log_json(rec.PAIR_SUMMARY, {"schema": "shoepack.pair_summary/1", "pair": self._pair, **summary})
        return None

    def packml(self, transition: Transition) -> object:
        self._log_json(rec.PACKML_STATE, {
            "schema": "shoepack.packml_transition/1", "previous": str(transition.previous.value),
            "state": str(transition.state.value), "cause": transition.cause, "time": transition.time,
            "step": transition.step, "fault": None if transition.fault is None else transition.fault.to_json(),
            "last_fault": None if transition.last_fault is None else transition.last_fault.to_json()})
        return None

    def close(self) -> None:
        """Stop the arm sampler (joined with a timeout); subclasses then close their sink."""
        self._closed = True  # events that still come (a late PackML change) are dropped from now on
        sampler, self._sampler = self._sampler, None
        if sampler is not None:
            sampler.stop(SAMPLER_JOIN_S)


class McapRecorder(FoxgloveObserver):
    """The observer writing an MCAP file (``cell run --record run.mcap``); open it with :meth:`open`."""

    def __init__(self, path: Path, context: foxglove.Context, writer: foxglove.mcap.MCAPWriter,
                 **options: Any) -> None:
        super().__init__(context, **options)
        self.path = path
        self._writer: foxglove.mcap.MCAPWriter | None = writer

    @classmethod
    def open(cls, path: str | Path, **options: Any) -> McapRecorder:
        """Create ``path`` (its folder too); OSError naming the path if it exists or cannot be written.

        An existing file is never overwritten: it may be the only recording of a real station's run.
        """
        target = Path(path)
        if target.exists():
            raise FileExistsError(f"--record {target}: the file exists; give a new name or remove it")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            context = foxglove.Context()
            writer = foxglove.open_mcap(target, context=context)
        except OSError as exc:
            raise OSError(f"--record {target}: cannot write the MCAP file: {exc}") from exc
        return cls(target, context, writer, **options)

    def close(self) -> None:
        super().close()
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()

    def written(self, pairs: int) -> str:
        topics = sum(1 for n in self.counts.values() if n)
        return (f"recorded {pairs} pair(s) in {self.path} (MCAP, {topics} topics: camera images, keypoints, arm, "
                f"tree, PackML; open it in Foxglove, check new weights with `cell replay {self.path}`)")


class LiveView(FoxgloveObserver):
    """The observer serving the same topics live to Foxglove (``cell run --foxglove 127.0.0.1:8765``)."""

    def __init__(self, server: foxglove.websocket.WebSocketServer, host: str, port: int,
                 context: foxglove.Context, **options: Any) -> None:
        super().__init__(context, **options)
        self.host = host
        self.port = port
        self._server: foxglove.websocket.WebSocketServer | None = server

    @classmethod
    def serve(cls, address: str, **options: Any) -> LiveView:
        """Serve on ``address`` (HOST:PORT, a loopback host; port 0: a free one); ValueError or OSError
        naming what is wrong (a host that is not loopback, a port taken)."""
        host, port = parse_loopback_address(address)
        context = foxglove.Context()
        try:
            server = foxglove.start_server(name="shoepack cell", host=host, port=port, context=context)
        except RuntimeError as exc:
            raise OSError(f"--foxglove {address}: cannot serve there: {exc}") from exc
        return cls(server, host, server.port, context, **options)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def close(self) -> None:
        super().close()
        server, self._server = self._server, None
        if server is not None:
            server.stop()


def parse_loopback_address(address: str) -> tuple[str, int]:
    """(host, port) of ``HOST:PORT`` (``[::1]:PORT`` for IPv6; ``localhost`` is 127.0.0.1).

    ValueError unless the host is a loopback address: the live view shows the cell's camera and
    state unauthenticated, so it binds loopback only (reach it from elsewhere by an SSH tunnel).
    """
    host, sep, port_text = address.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--foxglove {address!r}: expected HOST:PORT, e.g. 127.0.0.1:{DEFAULT_FOXGLOVE_PORT}")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--foxglove {address!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"--foxglove {address!r}: port {port} is outside 0..65535 (0: a free port)")
    if host == "localhost":
        host = "127.0.0.1"
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"--foxglove {address!r}: {host!r} is not an IP address; the live view binds a loopback "
                         "address such as 127.0.0.1") from None
    if not ip.is_loopback:
        raise ValueError(f"--foxglove {address!r}: {host} is not a loopback address; the live view is "
                         "unauthenticated and binds loopback only (127.0.0.1 or ::1; use an SSH tunnel to view "
                         "it from another machine)")
    return host, port


def _tree_params() -> PackParams | None:
    """The parameters of the tree that runs now (on the blackboard, from install_services), if any."""
    try:
        value = py_trees.blackboard.Blackboard.get(wm.PARAMS)
    except KeyError:
        return None
    return value if isinstance(value, wm.PackParams) else None
