"""Loopback config, station config loading and the key space."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
import zenoh

from hal.transport.config import (
    DEFAULT_ENDPOINT,
    free_loopback_endpoint,
    load_config,
    loopback_config,
    open_session,
)
from hal.transport.keys import KeySpace


def test_loopback_config_is_peer_with_scouting_off_and_only_given_endpoints() -> None:
    endpoint = "tcp/127.0.0.1:17001"
    config = loopback_config(listen=[endpoint], connect=["tcp/127.0.0.1:17002"])
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("scouting/gossip/enabled")) is False
    assert json.loads(config.get_json("listen/endpoints")) == [endpoint]
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:17002"]


def test_pure_in_process_session_has_no_endpoints_and_still_delivers_locally() -> None:
    config = loopback_config()
    assert json.loads(config.get_json("listen/endpoints")) == []
    with open_session(config) as session:
        got: list[bytes] = []
        arrived = threading.Event()

        def on_sample(sample: zenoh.Sample) -> None:
            got.append(sample.payload.to_bytes())
            arrived.set()

        sub = session.declare_subscriber("t/x", on_sample)
        session.put("t/x", b"hello")
        arrived.wait(10.0)  # delivered on zenoh's own thread, not inside put(); a hang guard only
        sub.undeclare()
    assert got == [b"hello"]


@pytest.mark.parametrize("endpoint", ["tcp/0.0.0.0:7447", "tcp/192.168.1.5:7447", "udp/127.0.0.1:7447",
                                      "tcp/127.0.0.1", "tcp/127.0.0.1:99999", "tcp/localhost:7447"])
def test_non_loopback_endpoints_are_refused_by_name(endpoint: str) -> None:
    with pytest.raises(ValueError, match=r"loopback|port"):
        loopback_config(listen=[endpoint])


def test_single_string_instead_of_list_is_refused() -> None:
    with pytest.raises(TypeError, match="sequence"):
        loopback_config(listen=DEFAULT_ENDPOINT)  # type: ignore[arg-type]


def test_load_config_reads_json5_and_names_bad_files(tmp_path: Path) -> None:
    good = tmp_path / "station.json5"
    good.write_text('{ mode: "peer", // a comment\n scouting: { multicast: { enabled: false } } }')
    assert json.loads(load_config(good).get_json("mode")) == "peer"
    with pytest.raises(FileNotFoundError, match=r"missing\.json5"):
        load_config(tmp_path / "missing.json5")
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(ValueError, match=r"bad\.json5"):
        load_config(bad)


def test_open_session_on_a_port_in_use_says_so() -> None:
    endpoint = free_loopback_endpoint()
    with open_session(loopback_config(listen=[endpoint])), \
            pytest.raises(ConnectionError, match=endpoint.split(":")[-1]):
        open_session(loopback_config(listen=[endpoint]))


def test_key_space_names_every_design_key() -> None:
    keys = KeySpace()
    assert keys.arm_state == "shoepack/cell0/arm/state"
    assert keys.arm_execute == "shoepack/cell0/arm/execute"
    assert keys.arm_stop == "shoepack/cell0/arm/stop"
    assert keys.gripper_state == "shoepack/cell0/gripper/state"
    assert keys.gripper_command == "shoepack/cell0/gripper/command"
    assert keys.camera_info == "shoepack/cell0/camera/info"
    assert keys.camera_capture == "shoepack/cell0/camera/capture"
    assert keys.cell_state == "shoepack/cell0/cell/state"
    assert keys.cell_command == "shoepack/cell0/cell/command"
    assert KeySpace("line_2").alive("arm") == "shoepack/line_2/alive/arm"


@pytest.mark.parametrize("cell_id", ["", "a/b", "cell*", "a b", "$x"])
def test_key_space_refuses_ids_that_are_not_one_chunk(cell_id: str) -> None:
    with pytest.raises(ValueError, match="cell_id"):
        KeySpace(cell_id)
