"""Fixtures: two loopback zenoh sessions in this process, a served simulated station, clients."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
import zenoh

from hal.sim.station import SimStation
from hal.transport.clients import ZenohArm, ZenohCamera, ZenohGripper
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from tests.hal.helpers import RecordingWorld
from tests.hal.transport.helpers import Served


@pytest.fixture
def sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """(device session listening, client session connecting) on a fresh loopback port."""
    endpoint = free_loopback_endpoint()
    device = open_session(loopback_config(listen=[endpoint]))
    client = open_session(loopback_config(connect=[endpoint]))
    yield device, client
    client.close()
    device.close()


def _served(sessions: tuple[zenoh.Session, zenoh.Session], world: RecordingWorld,
            time_scale: float) -> Iterator[Served]:
    device_session, client_session = sessions
    keys = KeySpace("test")
    station = SimStation(world, time_scale=time_scale)
    servers = station.serve(device_session, keys)
    arm, gripper, camera = (ZenohArm(client_session, keys), ZenohGripper(client_session, keys),
                            ZenohCamera(client_session, keys))
    for client in (arm, gripper, camera):
        client.connect()
        assert client.wait_for_device(5.0), f"{client.device} token not seen"
    yield Served(station, world, arm, gripper, camera, keys, client_session)
    for client in (arm, gripper, camera):
        client.close()
    servers.close()
    station.close()


@pytest.fixture
def served(sessions: tuple[zenoh.Session, zenoh.Session],
           recording_world: type[RecordingWorld]) -> Iterator[Served]:
    """A SimStation at infinite time scale behind servers, with connected clients."""
    yield from _served(sessions, recording_world(), math.inf)


@pytest.fixture
def served_realtime(sessions: tuple[zenoh.Session, zenoh.Session],
                    recording_world: type[RecordingWorld]) -> Iterator[Served]:
    """The same at real time (for stops and concurrent requests)."""
    yield from _served(sessions, recording_world(), 1.0)
