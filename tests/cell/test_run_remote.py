"""`cell run --config` against `python -m cell devices --sim` in another process (always stopped here)."""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from cell.cli import main
from hal.transport.config import free_loopback_endpoint

if TYPE_CHECKING:
    from typing import Any

    from tests.devices import DeviceFactory, DeviceProcess

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def remote(
        tmp_path_factory: pytest.TempPathFactory,
        module_device_process: DeviceFactory) -> Iterator[tuple[DeviceProcess, Path]]:
    """A sandal cell in a child process and a station.toml that reaches it."""
    endpoint = free_loopback_endpoint()
    device = module_device_process(endpoint, "--cell-id", "remote1", "--shoe", "sandal", "--seed", "9")
    config = tmp_path_factory.mktemp("station") / "station.toml"
    config.write_text(f"""
[station]
cell_id = "remote1"
simulated = true

[zenoh]
connect = ["{endpoint}"]

[perception]
mode = "oracle"

[timeouts]
device_wait_s = 10.0
pair_s = 120.0
""", encoding="utf-8")
    try:
        yield device, config
    finally:
        assert device.stop() == 0


def test_a_pair_packs_on_the_remote_simulated_station(
        remote: tuple[DeviceProcess, Path], capsys: pytest.CaptureFixture[str],
        assert_design_layout: Callable[[dict[str, Any]], None]) -> None:
    device, config = remote
    assert "sim of shoepack/remote1" in device.ready_line
    assert main(["run", "--config", str(config), "--combo", "side+bottom", "--seed", "5", "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out.splitlines()[0])
    assert_design_layout(summary)
    assert summary["success"] is True and (summary["shoe"], summary["combo"]) == ("sandal", "side+bottom")
    assert summary["steps"][0]["skill"] == "push" and summary["final"]["checks"]["packed"]
    assert "station shoepack/remote1 over zenoh" in captured.err


def test_the_shoe_type_must_match_the_remote_station(remote: tuple[DeviceProcess, Path],
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--config", str(remote[1]), "--shoe", "sports"]) == 2
    assert "--shoe 'sports' but the station simulates 'sandal' shoes" in capsys.readouterr().err


def test_an_absent_station_is_reported_not_waited_for_forever(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "station.toml"
    config.write_text(f'[zenoh]\nconnect = ["{free_loopback_endpoint()}"]\n[timeouts]\ndevice_wait_s = 0.5\n'
                      '[perception]\nmode = "oracle"\n', encoding="utf-8")
    assert main(["run", "--config", str(config)]) == 2
    assert "no arm on shoepack/cell0 within 0.5 s" in capsys.readouterr().err


def test_a_station_that_dies_mid_pair_halts_it_with_the_reason(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], device_process: DeviceFactory) -> None:
    endpoint = free_loopback_endpoint()
    device = device_process(endpoint, "--time-scale", "2")  # a pair takes several seconds of wall time
    config = tmp_path / "station.toml"
    config.write_text(f'[zenoh]\nconnect = ["{endpoint}"]\nlease_ms = 500\n[perception]\nmode = "oracle"\n',
                      encoding="utf-8")
    killer = threading.Timer(2.5, device.kill)
    killer.start()
    try:
        rc = main(["run", "--config", str(config), "--combo", "side+bottom", "--seed", "1", "--json"])
    finally:
        killer.cancel()
        device.stop()
    captured = capsys.readouterr()
    summary = json.loads(captured.out.splitlines()[0])
    assert rc == 1 and summary["success"] is False and summary["final"] is None
    assert "halt_reason" in summary and summary["failure"] == summary["halt_reason"]
    assert any(word in summary["failure"] for word in ("missing", "unavailable", "not present", "gone"))
    assert "ended early: the cell is Held" in captured.err
