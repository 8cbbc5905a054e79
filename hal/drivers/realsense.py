"""The RealSense D415 behind :class:`hal.interfaces.Camera`: aligned colour + depth from pyrealsense2.

``CameraServer`` serves a :class:`RealsenseCamera` on the same keys and schemas as the simulated
camera (docs/hal.md), so the controller cannot tell them apart: colour RGB uint8, depth aligned to the
colour image in millimetres (uint16, 0 = no reading), intrinsics of the colour stream read from the
device. Where frames come from is a small seam, :class:`FrameSource`: :class:`PipelineSource` opens a
real device (or a ``.db3`` recording) through ``rs.pipeline``; tests give a software-device source,
because a ``rs.software_device`` cannot be opened through a pipeline.

pyrealsense2 is imported when a source opens, not when this module is imported, so the station's
wiring, the doctor and the docs build on machines without the library (it needs the system library
libusb-1.0, Debian ``libusb-1.0-0``, and the ``hardware`` extra).
"""

from __future__ import annotations

import abc
import importlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hal.interfaces import (
    Camera,
    DeviceAlreadyConnectedError,
    DeviceError,
    DeviceNotConnectedError,
    DeviceUnavailableError,
    StaleFrameError,
)
from hal.messages import CameraInfo, CameraIntrinsics, MessageError, RgbdFrame

D415_SIZES = ((640, 480), (1280, 720))
"""Colour and depth resolutions both D415 streams offer (the aligned frame has the colour's)."""
D415_RATES = (6, 15, 30)
"""Frame rates (Hz) both streams offer at those resolutions."""


def import_pyrealsense2() -> Any:
    """The pyrealsense2 module; raises DeviceError saying what to install when it cannot be imported."""
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as exc:
        raise DeviceError(
            f"pyrealsense2 cannot be imported ({exc}): install the 'hardware' extra "
            "(pip install -e '.[hardware]') and the system library libusb-1.0 (Debian: libusb-1.0-0)") from exc


class WrongCameraError(DeviceUnavailableError):
    """A RealSense answers, but its serial number is not the one the station config names."""


@dataclass(frozen=True)
class RealsenseConfig:
    """How to open the station's D415; validated on construction, each error naming its field.

    ``serial`` is required so a station never silently uses whichever camera is plugged in (two
    cells side by side, a spare on the bench). ``max_frame_age_s`` bounds how old a frame may be
    when it is handed out: a perception result on a frame from before the last motion would plan
    on a scene that is gone.
    """

    serial: str
    width: int = 640
    height: int = 480
    fps: int = 30
    max_frame_age_s: float = 0.5
    connect_timeout_s: float = 10.0
    frames_timeout_s: float = 2.0
    name: str = "d415"

    def __post_init__(self) -> None:
        if not isinstance(self.serial, str) or not self.serial.strip():
            raise ValueError(f"serial: the camera's serial number is required (a non-empty string), got "
                             f"{self.serial!r}; `rs-enumerate-devices -s` prints it")
        for field in ("width", "height", "fps"):
            value = getattr(self, field)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f"{field}: expected an integer, got {value!r}")
        if (self.width, self.height) not in D415_SIZES:
            sizes = ", ".join(f"{w}x{h}" for w, h in D415_SIZES)
            raise ValueError(f"width, height: {self.width}x{self.height} is not a D415 colour+depth mode "
                             f"(one of {sizes})")
        if self.fps not in D415_RATES:
            raise ValueError(f"fps: {self.fps} is not a D415 rate (one of {', '.join(map(str, D415_RATES))})")
        for field in ("max_frame_age_s", "connect_timeout_s", "frames_timeout_s"):
            value = getattr(self, field)
            if (not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value)
                    or value <= 0):
                raise ValueError(f"{field}: expected a positive number of seconds, got {value!r}")
        if self.max_frame_age_s < 1.0 / self.fps:
            raise ValueError(f"max_frame_age_s: {self.max_frame_age_s} s is shorter than one frame period at "
                             f"{self.fps} Hz ({1.0 / self.fps:.3f} s): every frame would be refused")
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {self.name!r}")


@dataclass(frozen=True)
class OpenedStreams:
    """What a source hands the camera once streaming: pyrealsense2 objects the camera reads its facts from.

    ``device`` (``rs.device``: serial number, name), ``color_profile`` (``rs.video_stream_profile`` of
    the colour stream: size, rate, intrinsics), ``depth_sensor`` (``rs.depth_sensor``: depth units).
    """

    device: Any
    color_profile: Any
    depth_sensor: Any


class FrameSource(abc.ABC):
    """Where framesets come from: the seam between the camera's logic and how a device is opened.

    ``live`` says whether frame timestamps are host time now (a device) or a recording's (playback,
    whose frames are as old as the recording: no age check applies).
    """

    live: bool = True

    @abc.abstractmethod
    def open(self) -> OpenedStreams:
        """Start streaming colour and depth; raises DeviceUnavailableError when no device can be opened."""

    @abc.abstractmethod
    def wait(self, timeout_s: float) -> Any:
        """The next ``rs.composite_frame`` with colour and depth; raises RuntimeError (pyrealsense2's) on
        a timeout or a lost device."""

    def poll(self) -> Any | None:
        """A frameset already waiting, without blocking, or None (a live source drains to the newest)."""
        return None

    @abc.abstractmethod
    def present(self) -> bool:
        """Whether the device is there now (listed by the library), without streaming from it."""

    @abc.abstractmethod
    def close(self) -> None:
        """Stop streaming; safe to call twice and after the device went away."""


class PipelineSource(FrameSource):
    """The real D415 through ``rs.pipeline``, or a ``.db3`` recording played back through the same pipeline.

    ``context_factory`` makes the ``rs.context`` whose device list is searched for the serial
    (tests add software devices to one to check the listing; a pipeline cannot stream from those).
    """

    def __init__(self, config: RealsenseConfig, *, playback: Path | str | None = None,
                 context_factory: Callable[[], Any] | None = None) -> None:
        self.config = config
        self.playback = Path(playback) if playback is not None else None
        self.live = self.playback is None
        self._context_factory = context_factory
        self._pipeline: Any = None

    def _context(self) -> Any:
        if self._context_factory is not None:
            return self._context_factory()
        return import_pyrealsense2().context()

    def listed_serials(self) -> dict[str, str]:
        """Serial number -> name of every RealSense the library sees now."""
        rs = import_pyrealsense2()
        found: dict[str, str] = {}
        for dev in self._context().query_devices():
            try:
                found[dev.get_info(rs.camera_info.serial_number)] = dev.get_info(rs.camera_info.name)
            except RuntimeError:
                continue  # a device going away while listed: it is not there
        return found

    def present(self) -> bool:
        if self.playback is not None:
            return self.playback.is_file()
        return self.config.serial in self.listed_serials()

    def _await_device(self) -> None:
        """Wait up to connect_timeout_s for the configured serial (a camera re-enumerates for seconds
        after a replug); raises WrongCameraError or DeviceUnavailableError naming what was found."""
        deadline = time.monotonic() + self.config.connect_timeout_s
        while True:
            found = self.listed_serials()
            if self.config.serial in found:
                return
            if time.monotonic() >= deadline:
                break
            time.sleep(0.1)
        if found:
            seen = ", ".join(f"{s} ({n})" for s, n in sorted(found.items()))
            raise WrongCameraError(f"RealSense serial {self.config.serial} is configured but not connected; "
                                   f"connected instead: {seen}. Set the camera serial in the station file or "
                                   "plug in the configured camera")
        raise DeviceUnavailableError(f"RealSense serial {self.config.serial}: no RealSense device connected "
                                     f"(waited {self.config.connect_timeout_s:.1f} s); check the USB 3 cable")

    def open(self) -> OpenedStreams:
        rs = import_pyrealsense2()
        cfg = rs.config()
        if self.playback is not None:
            if not self.playback.is_file():
                raise DeviceUnavailableError(f"RealSense recording {self.playback}: no such file")
            cfg.enable_device_from_file(str(self.playback), repeat_playback=False)
        else:
            self._await_device()
            cfg.enable_device(self.config.serial)
            c = self.config
            cfg.enable_stream(rs.stream.color, c.width, c.height, rs.format.rgb8, c.fps)
            cfg.enable_stream(rs.stream.depth, c.width, c.height, rs.format.z16, c.fps)
        pipeline = rs.pipeline(self._context())
        try:
            profile = pipeline.start(cfg)
        except RuntimeError as exc:
            what = self.playback if self.playback is not None else f"serial {self.config.serial}"
            raise DeviceUnavailableError(f"RealSense {what} cannot start colour+depth at {self.config.width}x"
                                         f"{self.config.height} {self.config.fps} Hz: {exc}") from exc
        self._pipeline = pipeline
        device = profile.get_device()
        if self.playback is not None:
            device.as_playback().set_real_time(False)  # every recorded frame, as fast as it is read
        else:
            for sensor in device.query_sensors():
                if sensor.supports(rs.option.global_time_enabled):
                    # timestamps in host time, so a frame's age is measured against the host clock
                    sensor.set_option(rs.option.global_time_enabled, 1)
        return OpenedStreams(device, profile.get_stream(rs.stream.color).as_video_stream_profile(),
                             device.first_depth_sensor())

    def wait(self, timeout_s: float) -> Any:
        if self._pipeline is None:
            raise RuntimeError("the pipeline is not started")
        return self._pipeline.wait_for_frames(max(1, int(timeout_s * 1000)))

    def poll(self) -> Any | None:
        if self._pipeline is None:
            return None
        frames = self._pipeline.poll_for_frames()
        return frames if frames else None

    def close(self) -> None:
        pipeline, self._pipeline = self._pipeline, None
        if pipeline is not None:
            try:
                pipeline.stop()
            except RuntimeError:
                pass  # already stopped by the library when the device went away


DRAIN_LIMIT = 16
"""At most this many queued framesets are skipped to reach the newest (a bound, not a wait)."""


def depth_to_mm(raw: NDArray[np.uint16], depth_scale: float) -> NDArray[np.uint16]:
    """Device depth units -> millimetres (what RgbdFrame carries); 0 stays "no reading".

    A reading beyond 65.535 m cannot be carried and is dropped to 0 rather than clipped to a false
    distance (only a depth unit coarser than 1 mm can produce one).
    """
    if abs(depth_scale - 0.001) < 1e-9:
        return np.array(raw, dtype=np.uint16, copy=True)
    mm = np.rint(raw.astype(np.float64) * (depth_scale * 1000.0))
    mm[mm > np.iinfo(np.uint16).max] = 0
    return mm.astype(np.uint16)


class RealsenseCamera(Camera):
    """The station's D415 as a :class:`hal.interfaces.Camera`.

    ``connect`` opens the source, checks the serial number and the stream mode against the config
    and reads intrinsics and depth units from the device. ``read`` returns the newest aligned frame,
    refuses one older than ``max_frame_age_s`` (StaleFrameError) and, when the device went away,
    raises DeviceUnavailableError and stops the stream; the next ``read`` (or ``close`` + ``connect``)
    opens it again once the device is back, so a served camera recovers from a replug by itself.
    ``wall_clock`` (seconds since the epoch) is what frame ages are measured against.
    """

    def __init__(self, config: RealsenseConfig, source_factory: Callable[[RealsenseConfig], FrameSource] | None = None,
                 *, wall_clock: Callable[[], float] = time.time) -> None:
        self.config = config
        self._source_factory = source_factory if source_factory is not None else PipelineSource
        self._wall_clock = wall_clock
        self._lock = threading.RLock()
        self._connected = False
        self._source: FrameSource | None = None
        self._info: CameraInfo | None = None
        self._align: Any = None
        self._seq = 0

    # ------------------------------------------------------------------------------- lifecycle

    def connect(self) -> None:
        with self._lock:
            if self._connected:
                raise DeviceAlreadyConnectedError(f"RealSense {self.config.serial} is already connected")
            self._open()
            self._connected = True

    def close(self) -> None:
        with self._lock:
            self._connected = False
            self._close_source()

    @property
    def is_connected(self) -> bool:
        return self._connected

    def device_present(self) -> bool:
        """Connected and streaming: false from the moment a read found the device gone until it is back."""
        return self._connected and self._source is not None

    def _close_source(self) -> None:
        source, self._source = self._source, None
        if source is not None:
            source.close()

    def _open(self) -> None:
        """Open a source, check it is the configured camera in the configured mode, read its facts."""
        rs = import_pyrealsense2()
        source = self._source_factory(self.config)
        streams = source.open()
        try:
            self._info = self._check(rs, streams)
            self._align = rs.align(rs.stream.color)
        except BaseException:
            source.close()
            raise
        self._source = source

    def _check(self, rs: Any, streams: OpenedStreams) -> CameraInfo:
        c = self.config
        serial = streams.device.get_info(rs.camera_info.serial_number)
        name = (streams.device.get_info(rs.camera_info.name)
                if streams.device.supports(rs.camera_info.name) else "RealSense")
        if serial != c.serial:
            raise WrongCameraError(f"RealSense serial {serial} ({name}) answered, but the station config names "
                                   f"serial {c.serial}: set the camera serial in the station file or plug in "
                                   "the configured camera")
        profile = streams.color_profile
        if (profile.width(), profile.height(), profile.fps()) != (c.width, c.height, c.fps):
            raise DeviceError(f"RealSense {serial}: the colour stream runs {profile.width()}x{profile.height()} at "
                              f"{profile.fps()} Hz, the config asks for {c.width}x{c.height} at {c.fps} Hz")
        intr = profile.get_intrinsics()
        try:
            intrinsics = CameraIntrinsics(int(intr.width), int(intr.height), float(intr.fx), float(intr.fy),
                                          float(intr.ppx), float(intr.ppy))
        except MessageError as exc:
            raise DeviceError(f"RealSense {serial}: the colour stream's intrinsics are unusable: {exc}") from exc
        scale = float(streams.depth_sensor.get_depth_scale())
        if not math.isfinite(scale) or scale <= 0:
            raise DeviceError(f"RealSense {serial}: depth units of {scale!r} m are not a positive length")
        return CameraInfo(intrinsics, scale, c.name)

    def _require(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"RealSense {self.config.serial} is not connected: call connect() first")

    # ------------------------------------------------------------------------------- camera

    def info(self) -> CameraInfo:
        """Intrinsics of the colour stream (the aligned frame's) and depth units as read at connect.

        ``depth_scale`` is the device's depth unit; the frames themselves always carry millimetres.
        """
        with self._lock:
            self._require()
            assert self._info is not None
            return self._info

    def read(self, timeout: float | None = None) -> RgbdFrame:
        """The newest aligned frame, waiting up to ``timeout`` (default frames_timeout_s) for one.

        Raises StaleFrameError for a frame older than max_frame_age_s, DeviceUnavailableError when the
        device went away or sent nothing in time, DeviceNotConnectedError before connect().
        """
        wait_s = self.config.frames_timeout_s if timeout is None else timeout
        if not math.isfinite(wait_s) or wait_s <= 0:
            raise ValueError(f"timeout: expected a positive number of seconds, got {timeout!r}")
        with self._lock:
            self._require()
            if self._source is None:
                self._reopen()
            source = self._source
            assert source is not None and self._info is not None
            try:
                frames = self._newest(source, wait_s)
                aligned = self._align.process(frames)
            except RuntimeError as exc:
                gone = not source.present()
                self._close_source()
                why = "went away" if gone else f"sent no complete frame within {wait_s:.2f} s"
                raise DeviceUnavailableError(f"RealSense {self.config.serial} {why}: {exc}") from exc
            return self._frame(aligned, source.live)

    def _reopen(self) -> None:
        """Open the stream again after the device went away; raises DeviceUnavailableError while it is absent."""
        try:
            self._open()
        except DeviceUnavailableError as exc:
            raise DeviceUnavailableError(f"RealSense {self.config.serial} is still away: {exc}") from exc

    @staticmethod
    def _newest(source: FrameSource, wait_s: float) -> Any:
        """A live source keeps streaming between reads: skip what queued up, else wait for the next one."""
        newest = None
        if source.live:
            for _ in range(DRAIN_LIMIT):
                frames = source.poll()
                if frames is None:
                    break
                newest = frames
        return newest if newest is not None else source.wait(wait_s)

    def _frame(self, aligned: Any, live: bool) -> RgbdFrame:
        rs = import_pyrealsense2()
        assert self._info is not None
        color_frame, depth_frame = aligned.get_color_frame(), aligned.get_depth_frame()
        if not color_frame or not depth_frame:
            raise DeviceError(f"RealSense {self.config.serial}: a frameset without both colour and depth")
        stamp_s = color_frame.get_timestamp() / 1000.0
        if live:
            self._check_age(rs, color_frame, stamp_s)
        color = np.array(np.asanyarray(color_frame.get_data()), dtype=np.uint8, copy=True)
        fmt = color_frame.get_profile().format()
        if fmt == rs.format.bgr8:
            color = np.ascontiguousarray(color[..., ::-1])
        elif fmt != rs.format.rgb8:
            raise DeviceError(f"RealSense {self.config.serial}: colour format {fmt} is neither rgb8 nor bgr8")
        raw = np.asanyarray(depth_frame.get_data())
        depth = depth_to_mm(raw, self._info.depth_scale)
        self._seq += 1
        try:
            return RgbdFrame(color, depth, self._info.intrinsics, stamp_s, self._seq)
        except MessageError as exc:
            raise DeviceError(f"RealSense {self.config.serial}: the aligned frame does not fit the camera: "
                              f"{exc}") from exc

    def _check_age(self, rs: Any, frame: Any, stamp_s: float) -> None:
        """Refuse a frame older than max_frame_age_s by the host clock.

        Global and system timestamps are host time; for a device clock (global time off) the host's
        time of arrival is used where the frame carries it. A frame with neither cannot be aged and
        is refused too: handing it out would let a frozen stream go unnoticed.
        """
        domain = frame.get_frame_timestamp_domain()
        if domain in (rs.timestamp_domain.global_time, rs.timestamp_domain.system_time):
            taken_s = stamp_s
        elif frame.supports_frame_metadata(rs.frame_metadata_value.time_of_arrival):
            taken_s = frame.get_frame_metadata(rs.frame_metadata_value.time_of_arrival) / 1000.0
        else:
            raise StaleFrameError(f"RealSense {self.config.serial}: the frame's age cannot be known (timestamp "
                                  f"domain {domain}, no time of arrival); enable global time on the camera")
        age = self._wall_clock() - taken_s
        if age > self.config.max_frame_age_s:
            raise StaleFrameError(f"RealSense {self.config.serial}: the newest frame is {age:.3f} s old, more than "
                                  f"max_frame_age_s {self.config.max_frame_age_s:.3f} s")
