"""Shared pieces of the transport tests: what the ``served`` fixtures hand a test.

Imported by ``tests/hal/transport/conftest.py``; the tests import ``Served`` from here only for their
type annotations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import zenoh

from hal.sim.station import SimStation
from hal.transport.clients import ZenohArm, ZenohCamera, ZenohGripper
from hal.transport.keys import KeySpace

if TYPE_CHECKING:
    from tests.hal.helpers import RecordingWorld


@dataclass
class Served:
    """A simulated station behind its zenoh servers, the world it records into, and connected clients."""

    station: SimStation
    world: RecordingWorld
    arm: ZenohArm
    gripper: ZenohGripper
    camera: ZenohCamera
    keys: KeySpace
    client_session: zenoh.Session
