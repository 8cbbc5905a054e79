"""A pyrealsense2 software device as a FrameSource: real library frames, injected from numpy arrays.

A ``rs.software_device`` cannot be opened through ``rs.pipeline``, so the driver's seam
(:class:`hal.drivers.realsense.FrameSource`) takes this instead: two software sensors (depth, colour)
on one ``rs.syncer``, frames injected with host timestamps (``global_time`` domain) a frame period
apart, which is what the syncer needs to pair them. Everything downstream (alignment, intrinsics,
depth units, serial number) is the real library's.
"""

from __future__ import annotations

import importlib
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from hal.drivers.realsense import FrameSource, OpenedStreams, RealsenseConfig

REQUIRE_ENV = "SHOEPACK_REQUIRE_HARDWARE_LIBS"


def require_pyrealsense2() -> Any:
    """pyrealsense2, or a skip with the reason; a failure instead where CI sets SHOEPACK_REQUIRE_HARDWARE_LIBS=1."""
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as exc:
        reason = f"pyrealsense2 cannot be imported ({exc}); install '.[hardware]' and libusb-1.0-0"
        if os.environ.get(REQUIRE_ENV) == "1":
            pytest.fail(f"{REQUIRE_ENV}=1 but {reason}", pytrace=False)
        pytest.skip(reason)


@dataclass
class Scene:
    """What the software camera sees: colour RGB at its size, depth in device units at its size."""

    color: NDArray[np.uint8]
    depth: NDArray[np.uint16]
    color_fx: float = 615.5
    color_fy: float = 616.0
    color_cx: float = 321.0
    color_cy: float = 239.0
    depth_fx: float = 600.0
    depth_fy: float = 600.0
    depth_cx: float = 320.0
    depth_cy: float = 240.0
    depth_units: float = 0.001
    age_s: float = 0.0
    """How long ago (host time) each injected frame claims it was taken."""


def flat_scene(width: int = 640, height: int = 480, *, depth_raw: int = 1000, depth_units: float = 0.001,
               depth_size: tuple[int, int] | None = None, same_intrinsics: bool = False) -> Scene:
    """A uniform scene: a colour gradient and a flat depth plane at ``depth_raw`` device units."""
    dw, dh = depth_size if depth_size is not None else (width, height)
    color = np.zeros((height, width, 3), np.uint8)
    color[..., 0] = (np.arange(width) % 256).astype(np.uint8)[None, :]
    color[..., 1] = (np.arange(height) % 256).astype(np.uint8)[:, None]
    color[..., 2] = 77
    scene = Scene(color, np.full((dh, dw), depth_raw, np.uint16), depth_units=depth_units,
                  color_cx=width / 2 + 1, color_cy=height / 2 - 1, depth_cx=dw / 2, depth_cy=dh / 2)
    if same_intrinsics:
        scene.depth_fx, scene.depth_fy = scene.color_fx, scene.color_fy
        scene.depth_cx, scene.depth_cy = scene.color_cx, scene.color_cy
    return scene


@dataclass
class SoftwareSource(FrameSource):
    """A software D415: serial ``serial``, streaming ``scene`` at ``fps`` while ``plugged``."""

    scene: Scene
    serial: str = "832112070001"
    fps: int = 30
    plugged: bool = True
    live: bool = True
    opened: int = 0
    _dev: Any = None
    _sensors: list[Any] = field(default_factory=list)
    _profiles: tuple[Any, Any] | None = None
    _sync: Any = None
    _n: int = 0
    _last_ts_ms: float = 0.0
    _keep: list[Any] = field(default_factory=list)

    def factory(self, config: RealsenseConfig) -> SoftwareSource:
        """The driver's ``source_factory``: this same source, so a test can unplug and replug it."""
        return self

    def _intrinsics(self, rs: Any, w: int, h: int, fx: float, fy: float, cx: float, cy: float) -> Any:
        i = rs.intrinsics()
        i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = w, h, fx, fy, cx, cy
        i.model, i.coeffs = rs.distortion.none, [0.0] * 5
        return i

    def build_device(self) -> Any:
        """The software device itself (also what a test adds to an ``rs.context`` to be listed)."""
        rs = require_pyrealsense2()
        s = self.scene
        dev = rs.software_device()
        dev.register_info(rs.camera_info.serial_number, self.serial)
        dev.register_info(rs.camera_info.name, "Intel RealSense D415 (software)")
        depth_sensor, color_sensor = dev.add_sensor("Stereo Module"), dev.add_sensor("RGB Camera")
        dh, dw = s.depth.shape
        ch, cw = s.color.shape[:2]
        dvs = rs.video_stream()
        dvs.type, dvs.index, dvs.uid, dvs.width, dvs.height = rs.stream.depth, 0, 0, dw, dh
        dvs.fps, dvs.bpp, dvs.fmt = self.fps, 2, rs.format.z16
        dvs.intrinsics = self._intrinsics(rs, dw, dh, s.depth_fx, s.depth_fy, s.depth_cx, s.depth_cy)
        cvs = rs.video_stream()
        cvs.type, cvs.index, cvs.uid, cvs.width, cvs.height = rs.stream.color, 0, 1, cw, ch
        cvs.fps, cvs.bpp, cvs.fmt = self.fps, 3, rs.format.rgb8
        cvs.intrinsics = self._intrinsics(rs, cw, ch, s.color_fx, s.color_fy, s.color_cx, s.color_cy)
        dp, cp = depth_sensor.add_video_stream(dvs), color_sensor.add_video_stream(cvs)
        depth_sensor.add_read_only_option(rs.option.depth_units, s.depth_units)
        ext = rs.extrinsics()
        ext.rotation, ext.translation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0]
        dp.register_extrinsics_to(cp, ext)
        self._dev, self._sensors = dev, [depth_sensor, color_sensor]
        self._profiles = (dp.as_video_stream_profile(), cp.as_video_stream_profile())
        return dev

    def open(self) -> OpenedStreams:
        from hal.interfaces import DeviceUnavailableError
        rs = require_pyrealsense2()
        if not self.plugged:
            raise DeviceUnavailableError(f"software RealSense {self.serial} is unplugged")
        self.build_device()
        assert self._profiles is not None
        self._sync = rs.syncer()
        for sensor, profile in zip(self._sensors, self._profiles, strict=True):
            sensor.open(profile)
            sensor.start(self._sync)
        self.opened += 1
        return OpenedStreams(self._dev, self._profiles[1], self._sensors[0].as_depth_sensor())

    def _inject(self, rs: Any) -> None:
        assert self._profiles is not None
        period_ms = 1000.0 / self.fps
        ts = max(time.time() * 1000.0 - self.scene.age_s * 1000.0, self._last_ts_ms + period_ms)
        self._last_ts_ms = ts
        self._n += 1
        depth, color = np.ascontiguousarray(self.scene.depth), np.ascontiguousarray(self.scene.color)
        self._keep[:] = [depth, color]  # the library reads the buffers after on_video_frame returns
        for sensor, profile, pixels, bpp in ((self._sensors[0], self._profiles[0], depth, 2),
                                             (self._sensors[1], self._profiles[1], color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = pixels, bpp, pixels.shape[1] * bpp
            f.timestamp, f.domain, f.frame_number = ts, rs.timestamp_domain.global_time, self._n
            f.profile = profile
            if bpp == 2:
                f.depth_units = self.scene.depth_units
            sensor.on_video_frame(f)

    def wait(self, timeout_s: float) -> Any:
        """Stream frames until the syncer pairs colour and depth; the library's RuntimeError on timeout."""
        rs = require_pyrealsense2()
        if self._sync is None:
            raise RuntimeError("software source is not open")
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if self.plugged:
                self._inject(rs)
            ok, frames = self._sync.try_wait_for_frames(max(1, int(min(remaining, 1.0 / self.fps) * 1000)))
            if ok and frames.get_depth_frame() and frames.get_color_frame():
                return frames
            if time.monotonic() >= deadline:
                if not self.plugged:
                    # what a device that stopped sending gives: the library's own timeout error
                    self._sync.wait_for_frames(1)
                raise RuntimeError(f"software RealSense {self.serial}: no colour+depth pair within {timeout_s} s")

    def present(self) -> bool:
        return self.plugged

    def close(self) -> None:
        for sensor in self._sensors:
            try:
                sensor.stop()
                sensor.close()
            except RuntimeError:
                pass  # never started (open failed half way)
        self._sensors, self._sync, self._dev, self._profiles = [], None, None, None


def record_db3(source: SoftwareSource, path: Path, frames: int = 10) -> None:
    """Record ``frames`` injected framesets of ``source``'s scene into a .db3 through ``rs.recorder``."""
    rs = require_pyrealsense2()
    dev = source.build_device()
    recorder = rs.recorder(str(path), dev)
    sensors = recorder.query_sensors()
    sync = rs.syncer()
    for sensor in sensors:
        sensor.open(sensor.get_stream_profiles()[0])
        sensor.start(sync)
    source._sync = sync
    try:
        for _ in range(frames):
            source._inject(rs)
            sync.try_wait_for_frames(1000)
    finally:
        for sensor in sensors:
            sensor.stop()
            sensor.close()
        del sensors, recorder
        source._sensors, source._sync, source._dev, source._profiles = [], None, None, None
