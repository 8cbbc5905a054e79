"""The sim control keys of a simulated cell (sim/reset, sim/world) through real loopback zenoh sessions."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from hal.interfaces import CommandRefusedError
from hal.sim.control import SimulatedCell, SimWorldClient, reset_key, snapshot_from_json, snapshot_to_json
from hal.transport.clients import ZenohCamera
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace

pytestmark = pytest.mark.slow

KEYS = KeySpace("simtest")


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[SimulatedCell, zenoh.Session]]:
    """A high-heel cell served on one session, a client session connected to it."""
    endpoint = free_loopback_endpoint()
    device = open_session(loopback_config(listen=[endpoint]))
    client = open_session(loopback_config(connect=[endpoint]))
    cell = SimulatedCell("high_heel", "high_heel", seed=4)
    servers = cell.serve(device, KEYS)
    yield cell, client
    servers.close()
    cell.close()
    client.close()
    device.close()


@pytest.fixture
def control(served: tuple[SimulatedCell, zenoh.Session]) -> Iterator[SimWorldClient]:
    with SimWorldClient(served[1], KEYS) as client:
        assert client.wait_for_device(5.0)
        yield client


def test_reset_puts_the_asked_pair_on_the_table_and_world_reports_ground_truth(
        served: tuple[SimulatedCell, zenoh.Session], control: SimWorldClient) -> None:
    cell, _ = served
    dump = control.reset("top+side", seed=7)
    assert sorted(s["state"] for s in dump["shoes"]) == ["side", "top"]
    assert dump == cell.world.dump() == control.dump()
    assert control.info() == {"shoe": "high_heel", "box": "high_heel",
                              "combos": ["top+top", "top+side", "side+side-io", "side+side-same"]}
    assert control.events() == []


def test_the_snapshot_survives_the_trip_exactly(served: tuple[SimulatedCell, zenoh.Session],
                                                control: SimWorldClient) -> None:
    cell, _ = served
    control.reset("side+side-io", seed=2)
    remote, local = control.snapshot(), cell.world.snapshot()
    assert snapshot_to_json(remote) == snapshot_to_json(local)
    assert np.allclose(remote.shoes[0].pose.matrix, local.shoes[0].pose.matrix)
    with pytest.raises(ValueError, match="expected schema"):
        snapshot_from_json({"schema": "other"})


@pytest.mark.parametrize(("payload", "expected"), [
    (b"not json", "not valid JSON"),
    (b"[1]", "must be a JSON object"),
    (json.dumps({"schema": "shoepack.sim_reset/2", "combo": "top+top", "seed": 1}).encode(),
     "unsupported schema version"),
    (b'{"schema": "shoepack.sim_reset/1", "seed": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", "nested too deep"),
    (json.dumps({"schema": "shoepack.sim_reset/1", "combo": "top+top", "seed": "1"}).encode(), "seed must be"),
    (json.dumps({"schema": "shoepack.sim_reset/1", "combo": "bottom+bottom", "seed": 1}).encode(),
     "'bottom+bottom' is not possible for shoe type 'high_heel'"),
])
def test_a_bad_reset_is_refused_naming_the_problem_and_the_world_keeps_serving(
        control: SimWorldClient, payload: bytes, expected: str) -> None:
    before = control.reset("top+top", seed=3)
    with pytest.raises(CommandRefusedError, match=re.escape(expected)):
        control._call(reset_key(KEYS), payload)
    assert control.dump() == before


def test_the_camera_renders_the_cell_world(served: tuple[SimulatedCell, zenoh.Session],
                                           control: SimWorldClient) -> None:
    control.reset("top+top", seed=5)
    with ZenohCamera(served[1], KEYS) as camera:
        assert camera.wait_for_device(5.0)
        frame = camera.read()
    table = int(np.median(frame.depth[frame.depth > 0]))
    assert 950 < table < 1050 and ((frame.depth > 0) & (frame.depth < table - 30)).mean() > 0.01  # shoes, box
