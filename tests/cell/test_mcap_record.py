"""`cell run --record run.mcap` writes a standard MCAP that Foxglove opens; `--foxglove` serves the same live."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import socket
import struct
import threading
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import py_trees
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from cell.cli import main
from cell.runtime.observers import Observers, PairObserver
from cell.tools import recording as rec
from cell.tools.mcap_recorder import LiveView, McapRecorder, parse_loopback_address
from domain.perceived import Perception
from hal.interfaces import DeviceUnavailableError
from hal.messages import ArmMode, D415_COLOR_640x480, JointState, RgbdFrame
from hal.robot import HOME_Q, default_robot
from tests.waiting import wait_until

ALL_TOPICS = {rec.CAMERA_IMAGE, rec.CAMERA_DEPTH, rec.CAMERA_CALIBRATION, rec.PERCEPTION_ANNOTATIONS,
              rec.PERCEPTION_RESULT, rec.ARM_JOINT_STATES, rec.ARM_STATE, rec.TRANSFORMS, rec.TREE_STATUS,
              rec.TREE_PARAMS, rec.PACKML_STATE, rec.SKILL_PLAN, rec.SKILL_STEP, rec.PAIR_SUMMARY, rec.CELL_INFO}
PER_FRAME = (rec.CAMERA_IMAGE, rec.CAMERA_DEPTH, rec.CAMERA_CALIBRATION, rec.PERCEPTION_ANNOTATIONS,
             rec.PERCEPTION_RESULT)


def read_back(path: Path) -> list[tuple[str, int, Any]]:
    """(topic, log time, decoded message) of every message, protobuf and JSON alike, in log-time order."""
    out: list[tuple[str, int, Any]] = []
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                out.append((channel.topic, message.log_time, json.loads(message.data)))
            else:
                decode = DecoderFactory().decoder_for(channel.message_encoding, schema)
                assert decode is not None, channel.topic
                out.append((channel.topic, message.log_time, decode(message.data)))
    return out


class FakeArm:
    """An arm state that a test sets; a DeviceError while ``missing``."""

    def __init__(self) -> None:
        self.q = tuple(HOME_Q)
        self.missing = False
        self.reads = 0

    def read_state(self) -> JointState:
        self.reads += 1
        if self.missing:
            raise DeviceUnavailableError("arm: no state")
        return JointState(q=self.q, mode=ArmMode.IDLE, stamp=1.0)


def sampler_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "mcap-arm-sampler"]


# ------------------------------------------------------------------------------ a real pair, recorded


@pytest.fixture(scope="module")
def recorded_pair(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, dict[str, Any], str]]:
    """One pair packed through the camera (the default perception), recorded as MCAP: path, summary, stderr."""
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["run", "--seed", "2", "--record", str(path), "--no-log", "--json"])
    assert rc == 0, err.getvalue()
    yield path, json.loads(out.getvalue().splitlines()[0]), err.getvalue()


@pytest.mark.slow
def test_a_recorded_pair_has_every_topic_and_says_where_it_went(
        recorded_pair: tuple[Path, dict[str, Any], str]) -> None:
    path, _, err = recorded_pair
    assert f"recorded 1 pair(s) in {path}" in err
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert {c.topic for c in summary.channels.values()} == ALL_TOPICS
    counts = summary.statistics.channel_message_counts if summary.statistics is not None else {}
    assert all(counts[c.id] > 0 for c in summary.channels.values())  # each topic holds messages
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert schemas[rec.CAMERA_IMAGE] == "foxglove.CompressedImage"  # standard schemas Foxglove shows as is
    assert schemas[rec.TRANSFORMS] == "foxglove.FrameTransforms"
    assert schemas[rec.PERCEPTION_RESULT] == "shoepack.perception/1"


@pytest.mark.slow
def test_message_counts_match_the_pairs_perceptions_and_steps(recorded_pair: tuple[Path, dict[str, Any], str]) -> None:
    path, pair, _ = recorded_pair
    messages = read_back(path)
    count = Counter(topic for topic, _, _ in messages)
    perceptions = count[rec.PERCEPTION_RESULT]
    assert all(count[topic] == perceptions for topic in PER_FRAME)  # every perception, with all of its frame
    assert count[rec.SKILL_STEP] == len(pair["steps"]) and perceptions >= len(pair["steps"]) + 1
    steps = [m for topic, _, m in messages if topic == rec.SKILL_STEP]
    assert [(s["skill"], s["result"]) for s in steps] == [(s["skill"], s["result"]) for s in pair["steps"]]
    plans = [m for topic, _, m in messages if topic == rec.SKILL_PLAN]  # each step's plan, recorded before it ran
    assert [p["skill"] for p in plans] == [s["skill"] for s in steps]
    assert all(p["robot_time_s"] > 0 and any(step["kind"] == "arm" for step in p["steps"]) for p in plans)
    recorded = [m for topic, _, m in messages if topic == rec.PAIR_SUMMARY]
    assert len(recorded) == 1 and recorded[0]["success"] == pair["success"] and recorded[0]["pair"] == 1
    states = [m["state"] for topic, _, m in messages if topic == rec.PACKML_STATE]
    assert "Execute" in states and states[-1] == "Complete"
    # a frame's messages share its log time: that is how a replay finds the image of a perception
    times = {topic: [t for tp, t, _ in messages if tp == topic] for topic in PER_FRAME}
    assert all(times[topic] == times[rec.PERCEPTION_RESULT] for topic in PER_FRAME)


@pytest.mark.slow
def test_images_decode_as_the_frames_perception_read(recorded_pair: tuple[Path, dict[str, Any], str]) -> None:
    path, pair, _ = recorded_pair
    messages = read_back(path)
    image = next(m for topic, _, m in messages if topic == rec.CAMERA_IMAGE)
    depth = next(m for topic, _, m in messages if topic == rec.CAMERA_DEPTH)
    calibration = next(m for topic, _, m in messages if topic == rec.CAMERA_CALIBRATION)
    colour = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)
    assert image.format == "png" and colour.shape == (calibration.height, calibration.width, 3)
    assert int(colour.max()) > 50  # a lit scene, not a black frame
    millimetres = np.frombuffer(depth.data, "<u2").reshape(depth.height, depth.width)
    assert depth.encoding == "16UC1" and (millimetres > 0).mean() > 0.5  # the table is in depth almost everywhere
    first = next(m for topic, _, m in messages if topic == rec.PERCEPTION_RESULT)
    assert first["ok"] and len(first["shoes"]) + len(first["shoes_in_box"]) == 2
    assert first["decision"]["skill"] == pair["steps"][0]["skill"]  # the tree ran what the planner decided
    annotations = next(m for topic, _, m in messages if topic == rec.PERCEPTION_ANNOTATIONS)
    assert len(annotations.circles) >= 2 * 5 and any("/" in t.text or t.text in ("top", "bottom", "side")
                                                     for t in annotations.texts)


@pytest.mark.slow
def test_transforms_follow_the_arms_joint_states(recorded_pair: tuple[Path, dict[str, Any], str]) -> None:
    path, _, _ = recorded_pair
    messages = read_back(path)
    joints = {t: m for topic, t, m in messages if topic == rec.ARM_JOINT_STATES}
    transforms = {t: m for topic, t, m in messages if topic == rec.TRANSFORMS}
    assert joints and set(joints) == set(transforms)  # one sample: one joint state and its transforms
    robot = default_robot()
    for t in list(joints)[:: max(1, len(joints) // 5)]:
        q = np.array([j.position for j in joints[t].joints])
        assert [j.name for j in joints[t].joints] == list(robot.joint_names)
        by_child = {(tf.parent_frame_id, tf.child_frame_id): tf for tf in transforms[t].transforms}
        assert set(by_child) == {("base", "flange"), ("flange", "tcp"), ("base", "camera")}
        flange = by_child[("base", "flange")].translation
        assert np.allclose([flange.x, flange.y, flange.z], robot.flange_pose(q)[:3, 3], atol=1e-9)
        assert by_child[("flange", "tcp")].translation.z == pytest.approx(robot.tcp_offset)


@pytest.mark.slow
def test_an_existing_recording_is_never_overwritten(recorded_pair: tuple[Path, dict[str, Any], str],
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    path, _, _ = recorded_pair
    before = path.read_bytes()
    assert main(["run", "--seed", "2", "--record", str(path), "--no-log", "--perception", "oracle"]) == 2
    assert "the file exists" in capsys.readouterr().err and path.read_bytes() == before


# ------------------------------------------------------------------------------ the recorder on its own


def scene_frame() -> RgbdFrame:
    k = D415_COLOR_640x480
    colour = np.zeros((k.height, k.width, 3), np.uint8)
    colour[100:200, 100:300] = (200, 30, 30)
    depth = np.full((k.height, k.width), 800, np.uint16)
    depth[:10] = 0
    return RgbdFrame(colour, depth, k, stamp=12.5, seq=3)


def test_a_frame_is_written_losslessly_and_the_sampler_stops_on_close(tmp_path: Path) -> None:
    py_trees.blackboard.Blackboard.clear()  # no tree runs (an earlier test's may have left its parameters)
    arm = FakeArm()
    recorder = McapRecorder.open(tmp_path / "sub" / "one.mcap", arm_rate_hz=200.0)
    recorder.start_pair(0)
    recorder.follow_arm(arm, np.eye(4), {"station": "a test", "perception": "oracle", "weights": None})
    frame = scene_frame()
    recorder.frame(frame, Perception(problems=("no shoe found",)), np.eye(4))
    wait_until(lambda: recorder.counts.get(rec.ARM_JOINT_STATES, 0) >= 3, "three arm samples")
    arm.missing = True  # the arm goes away: sampling goes on quietly
    reads = arm.reads
    wait_until(lambda: arm.reads > reads + 2, "samples tried while the arm is missing")
    recorder.close()
    assert not sampler_threads()
    messages = read_back(tmp_path / "sub" / "one.mcap")
    image = next(m for topic, _, m in messages if topic == rec.CAMERA_IMAGE)
    colour = cv2.cvtColor(cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.array_equal(colour, frame.color)  # lossless: a replay perceives exactly these pixels
    depth = next(m for topic, _, m in messages if topic == rec.CAMERA_DEPTH)
    assert np.array_equal(np.frombuffer(depth.data, "<u2").reshape(frame.depth.shape), frame.depth)
    result = next(m for topic, _, m in messages if topic == rec.PERCEPTION_RESULT)
    assert result["pair"] == 1 and result["problems"] == ["no shoe found"] and result["frame_stamp"] == 12.5
    assert result["decision"] is None  # no tree ran: no parameters to decide with
    texts = next(m for topic, _, m in messages if topic == rec.PERCEPTION_ANNOTATIONS).texts
    assert any("no shoe found" in t.text for t in texts)
    states = [m for topic, _, m in messages if topic == rec.ARM_STATE]
    assert states and all(s["q"] == list(HOME_Q) for s in states)


def test_a_failing_recorder_does_not_stop_the_others(tmp_path: Path) -> None:
    """A full disk raises from the recorder's event; the pair loop's Observers log it and go on."""

    class Heard(PairObserver):
        frames = 0

        def frame(self, frame: RgbdFrame, perception: Perception, world_T_camera: Any) -> object:
            Heard.frames += 1
            return None

    recorder = McapRecorder.open(tmp_path / "full.mcap")

    class DiskFull:
        def log(self, *args: Any, **kwargs: Any) -> None:
            raise OSError(28, "No space left on device")

    recorder._image = DiskFull()  # type: ignore[assignment]
    observers = Observers([recorder, Heard()])
    try:
        observers.frame(scene_frame(), Perception(), np.eye(4))
        observers.frame(scene_frame(), Perception(), np.eye(4))
    finally:
        observers.close()
    assert Heard.frames == 2


# ------------------------------------------------------------------------------ live


class FoxgloveClient:
    """The least of a Foxglove WebSocket client (RFC 6455 over a socket): enough to see what a server serves."""

    def __init__(self, port: int, timeout: float = 10.0) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)  # timeout: a hang guard
        self.buffer = b""
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
        while b"\r\n\r\n" not in self.buffer:
            self.buffer += self._recv()
        head, self.buffer = self.buffer.split(b"\r\n\r\n", 1)
        assert head.startswith(b"HTTP/1.1 101"), head

    def _recv(self) -> bytes:
        data = self.sock.recv(65536)
        if not data:
            raise ConnectionError("the server closed the connection")
        return data

    def _take(self, n: int) -> bytes:
        while len(self.buffer) < n:
            self.buffer += self._recv()
        out, self.buffer = self.buffer[:n], self.buffer[n:]
        return out

    def receive(self) -> tuple[int, bytes]:
        """(opcode, payload) of the next frame (the server never masks)."""
        b0, b1 = self._take(2)
        n = b1 & 0x7F
        if n == 126:
            (n,) = struct.unpack(">H", self._take(2))
        elif n == 127:
            (n,) = struct.unpack(">Q", self._take(8))
        return b0 & 0x0F, self._take(n)

    def send(self, obj: dict[str, Any]) -> None:
        data, mask = json.dumps(obj).encode(), os.urandom(4)
        assert len(data) < 126
        self.sock.sendall(bytes([0x81, 0x80 | len(data)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def close(self) -> None:
        try:
            self.sock.sendall(bytes([0x88, 0x80]) + os.urandom(4))  # a close frame (masked, no payload)
        except OSError:
            pass  # the server went first
        self.sock.close()


def test_the_live_view_serves_the_topics_and_the_arm_as_it_moves() -> None:
    arm = FakeArm()
    live = LiveView.serve("127.0.0.1:0")
    client = None
    try:
        live.follow_arm(arm, np.eye(4))
        client = FoxgloveClient(live.port)
        channels: dict[str, int] = {}
        while rec.ARM_STATE not in channels:
            opcode, payload = client.receive()
            message = json.loads(payload) if opcode == 1 else {}
            if message.get("op") == "advertise":
                channels.update({c["topic"]: c["id"] for c in message["channels"]})
        assert {rec.CAMERA_IMAGE, rec.PERCEPTION_RESULT, rec.TRANSFORMS} <= set(channels)
        arm.q = (0.1, -1.0, 1.2, -1.5, -1.5, 0.3)
        client.send({"op": "subscribe", "subscriptions": [{"id": 5, "channelId": channels[rec.ARM_STATE]}]})
        while True:
            opcode, payload = client.receive()
            if opcode == 2 and payload[0] == 1:  # message data: op, subscription id, log time, the message
                (subscription,) = struct.unpack_from("<I", payload, 1)
                state = json.loads(payload[13:])
                assert subscription == 5 and state["schema"] == "shoepack.arm_state/1"
                if state["q"] == list(arm.q):
                    break
    finally:
        if client is not None:
            client.close()
        live.close()
    assert not sampler_threads()
    wait_until(lambda: not listening(live.port), "the server stops listening")  # it stops on its own thread


def listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=2.0).close()
    except OSError:
        return False
    return True


def test_the_live_view_binds_the_loopback_port_it_is_given() -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    live = LiveView.serve(f"127.0.0.1:{port}")
    try:
        assert live.port == port and live.url == f"ws://127.0.0.1:{port}"
        FoxgloveClient(port).close()
        with pytest.raises(OSError, match="cannot serve there"):  # the port is taken now
            LiveView.serve(f"127.0.0.1:{port}")
    finally:
        live.close()


@pytest.mark.parametrize("address", ["0.0.0.0:8765", "192.168.1.20:8765", "[::]:8765", "example.com:8765"])
def test_a_live_view_off_loopback_is_refused_with_why(address: str) -> None:
    with pytest.raises(ValueError, match="loopback"):
        parse_loopback_address(address)


@pytest.mark.parametrize("address", ["127.0.0.1", "127.0.0.1:http", "127.0.0.1:70000"])
def test_a_malformed_live_address_is_refused_with_why(address: str) -> None:
    with pytest.raises(ValueError, match="--foxglove"):
        parse_loopback_address(address)


def test_loopback_addresses_are_accepted() -> None:
    assert parse_loopback_address("127.0.0.1:8765") == ("127.0.0.1", 8765)
    assert parse_loopback_address("localhost:0") == ("127.0.0.1", 0)
    assert parse_loopback_address("[::1]:9000") == ("::1", 9000)


def test_cell_run_refuses_a_live_view_off_loopback_before_starting(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--foxglove", "0.0.0.0:8765", "--no-log", "--seed", "1"]) == 2
    err = capsys.readouterr().err
    assert "0.0.0.0 is not a loopback address" in err and "Traceback" not in err
