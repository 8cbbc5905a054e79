"""The D415 driver against the real pyrealsense2: software-device frames, a .db3 played through the pipeline.

Nothing of our own is mocked: frames go through the library's syncer, alignment, stream profiles and
depth sensor; the pipeline source lists devices of a real ``rs.context`` and plays a recording made
here with ``rs.recorder``. Skipped without pyrealsense2, failed instead under SHOEPACK_REQUIRE_HARDWARE_LIBS=1.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hal.drivers.realsense import PipelineSource, RealsenseCamera, RealsenseConfig, WrongCameraError, depth_to_mm
from hal.interfaces import (
    CommandRefusedError,
    DeviceAlreadyConnectedError,
    DeviceNotConnectedError,
    DeviceUnavailableError,
    StaleFrameError,
)
from hal.transport.clients import ZenohCamera
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from hal.transport.servers import CameraServer
from tests.hal.drivers.realsense_fixtures import SoftwareSource, flat_scene, record_db3, require_pyrealsense2

SERIAL = "832112070001"


@pytest.fixture
def rs() -> Any:
    return require_pyrealsense2()


def config(**overrides: Any) -> RealsenseConfig:
    values: dict[str, Any] = {"serial": SERIAL, "connect_timeout_s": 0.3, "frames_timeout_s": 2.0}
    values.update(overrides)
    return RealsenseConfig(**values)


@pytest.fixture
def source(rs: Any) -> SoftwareSource:
    return SoftwareSource(flat_scene(), serial=SERIAL)


@pytest.fixture
def camera(source: SoftwareSource) -> Iterator[RealsenseCamera]:
    cam = RealsenseCamera(config(), source.factory)
    cam.connect()
    yield cam
    cam.close()


# ----------------------------------------------------------------------------------------- config


@pytest.mark.parametrize(("overrides", "field"), [
    ({"serial": ""}, "serial"), ({"width": 800}, "width, height"), ({"height": 720}, "width, height"),
    ({"fps": 60}, "fps"), ({"fps": 30.0}, "fps"), ({"max_frame_age_s": 0.0}, "max_frame_age_s"),
    ({"max_frame_age_s": 0.01}, "max_frame_age_s"), ({"connect_timeout_s": float("nan")}, "connect_timeout_s"),
    ({"frames_timeout_s": -1}, "frames_timeout_s"), ({"name": ""}, "name"),
])
def test_config_refuses_a_bad_field_by_name(overrides: dict[str, Any], field: str) -> None:
    values: dict[str, Any] = {"serial": SERIAL, **overrides}
    with pytest.raises(ValueError, match=f"^{field}:"):
        RealsenseConfig(**values)


def test_config_accepts_every_d415_mode() -> None:
    for w, h in ((640, 480), (1280, 720)):
        for fps in (6, 15, 30):
            assert RealsenseConfig(SERIAL, w, h, fps).fps == fps


def test_depth_units_convert_to_millimetres_and_overflow_is_no_reading() -> None:
    raw = np.array([[0, 5000, 65535]], np.uint16)
    assert depth_to_mm(raw, 0.0001).tolist() == [[0, 500, 6554]]
    assert depth_to_mm(raw, 0.001).tolist() == raw.tolist()
    assert depth_to_mm(raw, 0.01).tolist() == [[0, 50000, 0]]


# ----------------------------------------------------------------------------------------- frames


def test_intrinsics_are_the_colour_stream_profiles(source: SoftwareSource, camera: RealsenseCamera) -> None:
    s = source.scene
    info = camera.info()
    i = info.intrinsics
    assert (i.width, i.height) == (640, 480)
    assert (i.fx, i.fy, i.cx, i.cy) == pytest.approx((s.color_fx, s.color_fy, s.color_cx, s.color_cy))
    assert (i.fx, i.cx) != pytest.approx((s.depth_fx, s.depth_cx))  # the colour stream's, not the depth's
    assert camera.read().intrinsics == i


def test_depth_scale_comes_from_the_depth_sensor_and_frames_carry_millimetres(rs: Any) -> None:
    source = SoftwareSource(flat_scene(depth_raw=5000, depth_units=0.0001, same_intrinsics=True), serial=SERIAL)
    with RealsenseCamera(config(), source.factory) as cam:
        assert cam.info().depth_scale == pytest.approx(0.0001)
        frame = cam.read()
    assert frame.depth.dtype == np.uint16
    # every reading is 0.5 m; alignment's reprojection leaves the odd hole (0 = no reading)
    assert set(np.unique(frame.depth)) <= {0, 500} and np.mean(frame.depth == 500) > 0.95


def test_depth_is_aligned_to_the_colour_image(rs: Any) -> None:
    source = SoftwareSource(flat_scene(1280, 720, depth_raw=800, depth_size=(640, 480)), serial=SERIAL)
    with RealsenseCamera(config(width=1280, height=720), source.factory) as cam:
        frame = cam.read()
    assert frame.color.shape == (720, 1280, 3) and frame.depth.shape == (720, 1280)
    assert np.array_equal(frame.color, source.scene.color)
    # the depth image (640 px at f=600) covers the colour image's centre (1280 px at f=615.5): ~656x492 px
    covered = frame.depth == 800
    assert covered[300:420, 400:880].all() and not covered[:100].any() and not covered[:, :250].any()
    assert set(np.unique(frame.depth)) <= {0, 800}
    assert 0.8 < covered.sum() / (656 * 492) < 1.05


def test_reads_count_up_and_stamps_are_host_seconds(camera: RealsenseCamera) -> None:
    first, second = camera.read(), camera.read()
    assert second.seq == first.seq + 1 and second.stamp > first.stamp > 1e9


def test_a_frame_older_than_the_maximum_age_is_refused(source: SoftwareSource, camera: RealsenseCamera) -> None:
    source.scene.age_s = 2.0
    with pytest.raises(StaleFrameError, match=r"s old, more than max_frame_age_s 0\.500"):
        camera.read()
    source.scene.age_s = 0.0
    assert camera.read().depth.shape == (480, 640)


# ----------------------------------------------------------------------------------------- devices


def test_a_camera_with_another_serial_is_refused_naming_both(rs: Any) -> None:
    source = SoftwareSource(flat_scene(), serial="999000111")
    cam = RealsenseCamera(config(), source.factory)
    with pytest.raises(WrongCameraError, match=f"999000111.*{SERIAL}"):
        cam.connect()
    assert not cam.is_connected and source._sync is None  # the source was closed again


class ListingContext:
    """A device list holding real software devices: pyrealsense2 2.59 does not list a software device
    added to an ``rs.context`` (``add_to``), so this stands in for the context's listing alone."""

    def __init__(self, *devices: Any) -> None:
        self.devices = list(devices)

    def query_devices(self) -> list[Any]:
        return self.devices


def test_pipeline_source_names_the_cameras_it_sees_when_the_configured_one_is_absent(rs: Any) -> None:
    ctx = ListingContext(SoftwareSource(flat_scene(), serial="999000111").build_device())
    cam = RealsenseCamera(config(), lambda c: PipelineSource(c, context_factory=lambda: ctx))
    with pytest.raises(WrongCameraError, match=f"{SERIAL} is configured but not connected.*999000111"):
        cam.connect()


def test_pipeline_source_without_any_camera_is_unavailable(rs: Any) -> None:
    cam = RealsenseCamera(config(), lambda c: PipelineSource(c, context_factory=rs.context))
    with pytest.raises(DeviceUnavailableError, match=f"{SERIAL}: no RealSense device connected"):
        cam.connect()
    assert not cam.device_present()


def test_connection_misuse_raises_typed_errors(source: SoftwareSource) -> None:
    cam = RealsenseCamera(config(), source.factory)
    with pytest.raises(DeviceNotConnectedError, match="call connect"):
        cam.read()
    with pytest.raises(DeviceNotConnectedError):
        cam.info()
    cam.connect()
    try:
        with pytest.raises(DeviceAlreadyConnectedError):
            cam.connect()
    finally:
        cam.close()
    cam.close()  # twice is fine


def test_a_device_that_goes_away_is_unavailable_and_comes_back(source: SoftwareSource,
                                                                camera: RealsenseCamera) -> None:
    camera.read()
    source.plugged = False
    with pytest.raises(DeviceUnavailableError, match="went away"):
        camera.read(timeout=0.3)
    assert camera.is_connected and not camera.device_present()
    with pytest.raises(DeviceUnavailableError, match="still away"):
        camera.read(timeout=0.3)
    source.plugged = True
    assert camera.read().depth.shape == (480, 640)  # reopened by the read itself
    assert camera.device_present() and source.opened == 2
    camera.close()
    camera.connect()  # and a later connect works
    assert camera.read().color.shape == (480, 640, 3)


# ----------------------------------------------------------------------------------------- playback


def test_a_recording_plays_back_through_the_real_pipeline(rs: Any, tmp_path: Path) -> None:
    path = tmp_path / "d415.db3"
    scene = flat_scene(depth_raw=5000, depth_units=0.0001, same_intrinsics=True)
    record_db3(SoftwareSource(scene, serial=SERIAL), path, frames=8)
    assert path.is_file()
    cam = RealsenseCamera(config(), lambda c: PipelineSource(c, playback=path))
    cam.connect()
    try:
        info = cam.info()
        assert info.depth_scale == pytest.approx(0.0001)
        assert (info.intrinsics.fx, info.intrinsics.cx) == pytest.approx((scene.color_fx, scene.color_cx))
        frame = cam.read(timeout=2.0)  # a recording's frames are old: no age check on playback
        assert np.array_equal(frame.color, scene.color)
        assert set(np.unique(frame.depth)) <= {0, 500} and np.mean(frame.depth == 500) > 0.95
    finally:
        cam.close()


def test_a_recording_of_another_camera_is_refused(rs: Any, tmp_path: Path) -> None:
    path = tmp_path / "other.db3"
    record_db3(SoftwareSource(flat_scene(), serial="999000111"), path, frames=4)
    cam = RealsenseCamera(config(), lambda c: PipelineSource(c, playback=path))
    with pytest.raises(WrongCameraError, match=f"999000111.*{SERIAL}"):
        cam.connect()


# ----------------------------------------------------------------------------------------- served


def test_served_on_the_camera_keys_the_zenoh_client_reads_the_same_frame(source: SoftwareSource,
                                                                          camera: RealsenseCamera) -> None:
    endpoint = free_loopback_endpoint()
    keys = KeySpace("test")
    with ExitStack() as stack:  # closed in reverse: client, server, client session, device session
        device_session = open_session(loopback_config(listen=[endpoint]))
        stack.callback(device_session.close)
        client_session = open_session(loopback_config(connect=[endpoint]))
        stack.callback(client_session.close)
        stack.callback(CameraServer(device_session, camera, keys).start().close)
        client = ZenohCamera(client_session, keys, timeout=5.0)
        client.connect()
        stack.callback(client.close)
        assert client.wait_for_device(5.0), "alive/camera token not seen"
        assert client.info() == camera.info()
        frame = client.read(timeout=5.0)
        assert frame.intrinsics == camera.info().intrinsics
        assert np.array_equal(frame.color, source.scene.color) and frame.depth.shape == (480, 640)
        source.plugged = False
        with pytest.raises(CommandRefusedError, match=r"camera/capture failed: .*went away"):
            client.read(timeout=5.0)
        source.plugged = True
        assert client.read(timeout=5.0).depth.shape == (480, 640)
