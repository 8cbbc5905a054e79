"""Station config: the shipped examples load, and every kind of mistake is named with file and key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cell.config import StationConfigError, load_station_config

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "config" / "station"


def test_sim_remote_example_loads_with_loopback_zenoh_and_oracle_perception() -> None:
    config = load_station_config(EXAMPLES / "sim-remote.toml")
    assert config.simulated and config.perception == "oracle" and config.cell_id == "cell0"
    assert config.connect == ("tcp/127.0.0.1:7447",) and config.zenoh_config is None
    zenoh_config = config.zenoh()
    assert json.loads(zenoh_config.get_json("mode")) == "peer"
    assert json.loads(zenoh_config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(zenoh_config.get_json("scouting/gossip/enabled")) is False
    assert np.allclose(config.camera_pose[:3, 3], (0.50, -0.05, 1.00))


def test_production_example_uses_its_explicit_zenoh_file_and_keypointnet() -> None:
    config = load_station_config(EXAMPLES / "production.toml")
    assert not config.simulated and config.perception == "keypointnet"
    assert config.zenoh_config == EXAMPLES / "production-zenoh.json5"
    assert json.loads(config.zenoh().get_json("mode")) == "client"
    assert config.timeouts.pair_s == 900.0
    assert config.arm is not None and config.arm.speed_fraction == 0.25 and config.arm.serial == "20235500001"
    assert config.gripper is not None and str(config.gripper.close_valve) == "tool digital output 0"
    assert config.gripper.close_valve.bit == 16 and config.gripper.open_valve is not None
    assert config.realsense is not None and config.realsense.serial == "123456789012"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "station.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("text", "expected"), [
    ("[station]\ncell = 'x'\n", "station.cell: unknown key"),
    ("[stations]\n", "[stations]: unknown section"),
    ("[station]\ncell_id = 'a/b'\n", "station.cell_id: cell_id 'a/b'"),
    ("[station]\nsimulated = 'yes'\n", "station.simulated: expected true or false"),
    ("[zenoh]\nconnect = ['tcp/10.0.0.1:7447']\n", "zenoh.connect: endpoint 'tcp/10.0.0.1:7447' is not a loopback"),
    ("[zenoh]\nconnect = []\n", "zenoh.connect: expected a non-empty list"),
    ("[zenoh]\nconfig = 'missing.json5'\n", "zenoh.config: file"),
    ("[zenoh]\nlease_ms = 5.5\n", "zenoh.lease_ms: expected an integer"),
    ("[camera]\nposition = [0, 0]\n", "camera.position: expected a list of 3 numbers"),
    ("[camera]\nrotation = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\n", "camera.rotation: not a rotation matrix"),
    ("[perception]\nmode = 'magic'\n", "perception.mode: expected one of keypointnet, oracle"),
    ("[station]\nsimulated = false\n[perception]\nmode = 'oracle'\n", "perception.mode: 'oracle' reads"),
    ("[timeouts]\npair_s = -1\n", "timeouts.pair_s: -1 is outside"),
    ("[station\n", "not valid TOML"),
    ("[faults]\ninject = ['sliip']\n", "faults.inject: unknown fault 'sliip'"),
    ("[faults]\ninject = 'slip'\n", "faults.inject: expected a list of fault strings"),
    ("[faults]\ninject = ['slip@0']\n", "faults.inject: fault 'slip@0': the step is 1-based"),
    ("[faults]\nseed = -1\n", "faults.seed: -1 is outside"),
    ("[station]\nsimulated = false\n[faults]\ninject = ['slip']\n", "faults.inject: faults act on the simulator"),
    ("[arm]\nhost = '127.0.0.2'\n", "[arm]: real device tables need station.simulated = false"),
    ("[station]\nsimulated = false\n[arm]\nspeed_fraction = 0.5\n", "arm.host: required"),
    ("[station]\nsimulated = false\n[arm]\nhost = 'robot one'\n", "arm.host: 'robot one' is neither"),
    ("[station]\nsimulated = false\n[arm]\nhost = 'r'\nspeed_fraction = 2\n", "arm.speed_fraction: 2 is outside"),
    ("[station]\nsimulated = false\n[arm]\nhost = 'r'\nworkspace_min = [1, 0, 0]\nworkspace_max = [0, 1, 1]\n",
     "arm.workspace_min (1.0, 0.0, 0.0) must be below workspace_max"),
    ("[station]\nsimulated = false\n[gripper]\nclose_valve = 'tool:2'\n", "gripper.close_valve: index: a tool digital output is 0..1"),
    ("[station]\nsimulated = false\n[gripper]\nclose_valve = 'valve'\n", "gripper.close_valve: expected \"tool:N\""),
    ("[station]\nsimulated = false\n[gripper]\nclose_valve = 'tool:0'\nopen_valve = 'tool:0'\n",
     "gripper.open_valve: tool digital output 0 is also the close valve"),
    ("[station]\nsimulated = false\n[realsense]\nserial = 'x'\nfps = 60\n", "realsense.fps: 60 is not a D415 rate"),
    ("[station]\nsimulated = false\n[arm]\nhost = 'r'\nwatchdog_s = 0.1\n",
     "arm.watchdog_s: 0.1 s is shorter than a servoStop from the station's top speed"),
])
def test_a_bad_config_is_refused_naming_file_key_and_problem(tmp_path: Path, text: str, expected: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(StationConfigError) as err:
        load_station_config(path)
    assert str(path) in str(err.value) and expected in str(err.value)


def test_every_problem_is_listed_at_once(tmp_path: Path) -> None:
    path = _write(tmp_path, "[station]\ncell_id = 3\ntable = 0\n[timeouts]\ncommand_s = 0\n")
    with pytest.raises(StationConfigError) as err:
        load_station_config(path)
    assert len(str(err.value).splitlines()) == 3


def test_connect_and_an_explicit_zenoh_file_exclude_each_other(tmp_path: Path) -> None:
    (tmp_path / "z.json5").write_text("{mode: 'peer'}", encoding="utf-8")
    path = _write(tmp_path, "[zenoh]\nconnect = ['tcp/127.0.0.1:7447']\nconfig = 'z.json5'\n")
    with pytest.raises(StationConfigError, match=r"either zenoh\.connect"):
        load_station_config(path)


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nowhere\.toml"):
        load_station_config(tmp_path / "nowhere.toml")


def test_faults_are_named_in_the_station_config(tmp_path: Path) -> None:
    path = _write(tmp_path, "[faults]\ninject = ['topple_overshoot@3', 'slip']\nseed = 11\n")
    config = load_station_config(path)
    assert config.faults == ("topple_overshoot@3", "slip") and config.fault_seed == 11
    assert load_station_config(_write(tmp_path, "[station]\n")).faults == ()
