"""Station config (``station.toml``): how ``cell run --config`` reaches a real or remote station.

Every key is documented in docs/station.md; examples live in config/station/. Loading validates the
whole file and raises :class:`StationConfigError` naming the file, the key and the problem (all
problems at once), so a typo never reaches the devices.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from numpy.typing import NDArray

from domain.scene import default_camera_pose
from hal.drivers.realsense import RealsenseConfig
from hal.drivers.ur_config import DigitalOutput, GripperIOConfig, URArmConfig
from hal.transport.config import (
    DEFAULT_ENDPOINT,
    DEFAULT_LEASE_MS,
    check_loopback_endpoint,
    load_config,
    loopback_config,
)
from hal.transport.keys import KeySpace

PERCEPTION_MODES = ("keypointnet", "oracle")


class StationConfigError(ValueError):
    """A station config that cannot be used; the message lists ``FILE: key: problem`` lines."""


@dataclass(frozen=True)
class Timeouts:
    """Seconds: wait for the devices' tokens, one command, one camera capture, one whole pair."""

    device_wait_s: float = 10.0
    command_s: float = 2.0
    capture_s: float = 5.0
    pair_s: float = 600.0


@dataclass(frozen=True)
class StationConfig:
    """A validated station config (see docs/station.md for each field's key and meaning)."""

    path: Path | None = None
    cell_id: str = "cell0"
    simulated: bool = True
    table_z: float = 0.0
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    zenoh_config: Path | None = None
    lease_ms: int = DEFAULT_LEASE_MS
    world_T_camera: tuple[tuple[float, ...], ...] = tuple(tuple(r) for r in default_camera_pose().tolist())
    perception: str = "keypointnet"
    weights: Path | None = None
    noise_m: float = 0.0
    timeouts: Timeouts = field(default_factory=Timeouts)
    faults: tuple[str, ...] = ()
    """``[faults] inject``: NAME[@STEP] faults fired into the simulated station in every pair (cell/faults.py)."""
    fault_seed: int | None = None
    """``[faults] seed``: seeds the faults (None: ``cell run --seed``)."""
    arm: URArmConfig | None = None
    """``[arm]``: the UR5e the real devices process drives (``cell devices --config``); None on a simulated station."""
    gripper: GripperIOConfig | None = None
    """``[gripper]``: which robot outputs drive the soft gripper's valves."""
    realsense: RealsenseConfig | None = None
    """``[realsense]``: the D415 (serial number, mode, frame age)."""
    state_rate_hz: float = 500.0
    """``[arm] state_rate_hz``: how often ``arm/state`` is published."""
    hmi_token_file: Path | None = None
    """``[hmi] token_file``: the operator token ``cell hmi`` requires of every command (docs/hmi.md)."""

    @property
    def keys(self) -> KeySpace:
        return KeySpace(self.cell_id)

    @property
    def camera_pose(self) -> NDArray[np.float64]:
        return np.array(self.world_T_camera, dtype=float)

    def zenoh(self) -> zenoh.Config:
        """The session config: the explicit json5 file if given, else a loopback-only peer that connects."""
        if self.zenoh_config is not None:
            return load_config(self.zenoh_config)
        return loopback_config(connect=list(self.connect), lease_ms=self.lease_ms)


# Each key: (section, key) -> (check, default). A check returns the converted value or raises ValueError.
Check = Callable[[Any, Path], Any]


def _number(lo: float, hi: float) -> Check:
    def check(v: Any, base: Path) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"expected a number, got {v!r}")
        if not lo <= v <= hi:
            raise ValueError(f"{v} is outside {lo}..{hi}")
        return float(v)
    return check


def _integer(lo: int, hi: int) -> Check:
    def check(v: Any, base: Path) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"expected an integer, got {v!r}")
        if not lo <= v <= hi:
            raise ValueError(f"{v} is outside {lo}..{hi}")
        return v
    return check


def _boolean(v: Any, base: Path) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"expected true or false, got {v!r}")
    return v


def _cell_id(v: Any, base: Path) -> str:
    if not isinstance(v, str):
        raise ValueError(f"expected a string, got {v!r}")
    KeySpace(v)  # raises ValueError naming the problem
    return v


def _endpoints(v: Any, base: Path) -> tuple[str, ...]:
    if not isinstance(v, list) or not v or not all(isinstance(e, str) for e in v):
        raise ValueError(f"expected a non-empty list of endpoint strings, got {v!r}")
    for e in v:
        check_loopback_endpoint(e)
    return tuple(v)


def _file(v: Any, base: Path) -> Path:
    if not isinstance(v, str) or not v:
        raise ValueError(f"expected a file path string, got {v!r}")
    path = Path(v) if Path(v).is_absolute() else base / v
    if not path.is_file():
        raise ValueError(f"file {str(path)!r} does not exist")
    return path


def _mode(v: Any, base: Path) -> str:
    if v not in PERCEPTION_MODES:
        raise ValueError(f"expected one of {', '.join(PERCEPTION_MODES)}, got {v!r}")
    return str(v)


def _faults(v: Any, base: Path) -> tuple[str, ...]:
    from cell.faults import parse_fault  # the catalogue lives with the injector

    if not isinstance(v, list) or not all(isinstance(f, str) for f in v):
        raise ValueError(f"expected a list of fault strings NAME or NAME@STEP, got {v!r}")
    return tuple(str(parse_fault(f)) for f in v)


def _string(v: Any, base: Path) -> str:
    if not isinstance(v, str) or not v.strip():
        raise ValueError(f"expected a non-empty string, got {v!r}")
    return v


def _output(v: Any, base: Path) -> DigitalOutput:
    """``"tool:0"`` or ``"standard:3"``."""
    kind, _, index = str(v).partition(":") if isinstance(v, str) else ("", "", "")
    if not index.isdigit():
        raise ValueError(f"expected \"tool:N\" or \"standard:N\" (a digital output), got {v!r}")
    return DigitalOutput(kind, int(index))


def _vector(n: int) -> Check:
    def check(v: Any, base: Path) -> tuple[float, ...]:
        if not isinstance(v, list) or len(v) != n:
            raise ValueError(f"expected a list of {n} numbers, got {v!r}")
        return tuple(_number(-1e3, 1e3)(x, base) for x in v)
    return check


def _matrix(rows: int, cols: int) -> Check:
    def check(v: Any, base: Path) -> tuple[tuple[float, ...], ...]:
        if (not isinstance(v, list) or len(v) != rows
                or not all(isinstance(r, list) and len(r) == cols for r in v)):
            raise ValueError(f"expected {rows} rows of {cols} numbers, got {v!r}")
        m = np.array([[_number(-1e3, 1e3)(x, base) for x in r] for r in v])
        return tuple(tuple(float(x) for x in r) for r in m)
    return check


_SCHEMA: dict[str, dict[str, Check]] = {
    "station": {"cell_id": _cell_id, "simulated": _boolean, "table_z": _number(-2.0, 2.0)},
    "zenoh": {"connect": _endpoints, "config": _file, "lease_ms": _integer(100, 600_000)},
    "camera": {"position": _vector(3), "rotation": _matrix(3, 3)},
    "perception": {"mode": _mode, "weights": _file, "noise_m": _number(0.0, 0.05)},
    "timeouts": {"device_wait_s": _number(0.1, 600.0), "command_s": _number(0.1, 600.0),
                 "capture_s": _number(0.1, 600.0), "pair_s": _number(1.0, 86_400.0)},
    "faults": {"inject": _faults, "seed": _integer(0, 2**63 - 1)},
    "hmi": {"token_file": _file},
    "arm": {"host": _string, "serial": _string, "rtde_frequency_hz": _number(1.0, 500.0),
            "state_rate_hz": _number(1.0, 1000.0), "servo_lookahead_s": _number(0.03, 0.2),
            "servo_gain": _number(100.0, 2000.0), "speed_fraction": _number(0.01, 1.0),
            "workspace_min": _vector(3), "workspace_max": _vector(3), "watchdog_s": _number(0.01, 10.0),
            "stop_deceleration": _number(0.1, 40.0), "connect_timeout_s": _number(0.1, 600.0),
            "probe_timeout_s": _number(0.1, 60.0)},
    "gripper": {"close_valve": _output, "open_valve": _output, "pressure_output": _integer(0, 1),
                "pressure_volts": _vector(2), "settle_s": _number(0.0, 10.0),
                "readback_timeout_s": _number(0.01, 10.0)},
    "realsense": {"serial": _string, "width": _integer(1, 4096), "height": _integer(1, 4096),
                  "fps": _integer(1, 90), "max_frame_age_s": _number(0.001, 60.0),
                  "connect_timeout_s": _number(0.1, 600.0), "frames_timeout_s": _number(0.1, 600.0)},
}

_DEVICE_SECTIONS: dict[str, tuple[type, str]] = {
    "arm": (URArmConfig, "host"), "gripper": (GripperIOConfig, "close_valve"), "realsense": (RealsenseConfig, "serial"),
}
"""The real devices' tables: the driver config each builds and the key it cannot do without."""


def load_station_config(path: str | Path) -> StationConfig:
    """Read and validate ``path``; raises FileNotFoundError or StationConfigError (every problem listed)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"station config {str(path)!r} does not exist")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StationConfigError(f"{path}: not valid TOML: {exc}") from exc
    problems: list[str] = []
    values: dict[tuple[str, str], Any] = {}
    for section, table in raw.items():
        if section not in _SCHEMA:
            problems.append(f"{path}: [{section}]: unknown section (known: {', '.join(_SCHEMA)})")
            continue
        if not isinstance(table, dict):
            problems.append(f"{path}: {section}: expected a [{section}] table")
            continue
        for key, value in table.items():
            check = _SCHEMA[section].get(key)
            if check is None:
                problems.append(f"{path}: {section}.{key}: unknown key (known: {', '.join(_SCHEMA[section])})")
                continue
            try:
                values[(section, key)] = check(value, path.parent)
            except ValueError as exc:
                problems.append(f"{path}: {section}.{key}: {exc}")
    config: StationConfig | None = None
    if not problems:
        try:
            config = _build(path, values)
        except ValueError as exc:
            problems.append(str(exc))
    if problems or config is None:
        raise StationConfigError("\n".join(problems))
    return config


def _build(path: Path, v: dict[tuple[str, str], Any]) -> StationConfig:
    if ("zenoh", "connect") in v and ("zenoh", "config") in v:
        raise ValueError(f"{path}: zenoh.config: give either zenoh.connect (loopback) or zenoh.config "
                         "(an explicit zenoh json5 file), not both")
    simulated = v.get(("station", "simulated"), True)
    mode = v.get(("perception", "mode"), "keypointnet")
    if mode == "oracle" and not simulated:
        raise ValueError(f"{path}: perception.mode: 'oracle' reads the simulator's ground truth (sim/world) "
                         "and needs station.simulated = true")
    faults = v.get(("faults", "inject"), ())
    if faults and not simulated:
        raise ValueError(f"{path}: faults.inject: faults act on the simulator; they need station.simulated = true "
                         "(a real station cannot be perturbed from the controller)")
    pose = default_camera_pose()
    if ("camera", "rotation") in v:
        rotation = np.array(v[("camera", "rotation")])
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-4) or np.linalg.det(rotation) < 0:
            raise ValueError(f"{path}: camera.rotation: not a rotation matrix (orthonormal, determinant +1)")
        pose[:3, :3] = rotation
    if ("camera", "position") in v:
        pose[:3, 3] = v[("camera", "position")]
    timeouts = Timeouts(**{k: v[("timeouts", k)] for k in _SCHEMA["timeouts"] if ("timeouts", k) in v})
    devices = _device_configs(path, v)
    if simulated and devices:
        raise ValueError(f"{path}: [{', '.join(devices)}]: real device tables need station.simulated = false")
    defaults = StationConfig()
    return StationConfig(
        path=path, cell_id=v.get(("station", "cell_id"), defaults.cell_id), simulated=simulated,
        table_z=v.get(("station", "table_z"), defaults.table_z),
        connect=v.get(("zenoh", "connect"), defaults.connect), zenoh_config=v.get(("zenoh", "config")),
        lease_ms=v.get(("zenoh", "lease_ms"), defaults.lease_ms),
        world_T_camera=tuple(tuple(float(x) for x in r) for r in pose), perception=mode,
        weights=v.get(("perception", "weights")), noise_m=v.get(("perception", "noise_m"), 0.0), timeouts=timeouts,
        faults=faults, fault_seed=v.get(("faults", "seed")), arm=devices.get("arm"), gripper=devices.get("gripper"),
        realsense=devices.get("realsense"), state_rate_hz=v.get(("arm", "state_rate_hz"), defaults.state_rate_hz),
        hmi_token_file=v.get(("hmi", "token_file")))


def _device_configs(path: Path, v: dict[tuple[str, str], Any]) -> dict[str, Any]:
    """The driver configs of the ``[arm]``, ``[gripper]`` and ``[realsense]`` tables present in the file."""
    built: dict[str, Any] = {}
    for section, (kind, required) in _DEVICE_SECTIONS.items():
        fields = {key: value for (s, key), value in v.items() if s == section and key != "state_rate_hz"}
        if not fields:
            continue
        if required not in fields:
            raise ValueError(f"{path}: {section}.{required}: required in a [{section}] table")
        fields = {k: tuple(x) if isinstance(x, tuple | list) else x for k, x in fields.items()}
        try:
            built[section] = kind(**fields)
        except ValueError as exc:
            raise ValueError(f"{path}: {section}.{exc}") from None
    return built
