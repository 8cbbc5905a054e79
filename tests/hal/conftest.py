"""Fixtures of the hal tests: the recording world and straight joint-space trajectories."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from hal.messages import JointTrajectory
from tests.hal.helpers import RecordingWorld
from tests.hal.helpers import ramp as _ramp


@pytest.fixture
def recording_world() -> type[RecordingWorld]:
    """The class of an empty table that remembers every motion and gripper call: call it for a fresh one."""
    return RecordingWorld


@pytest.fixture
def ramp() -> Callable[..., JointTrajectory]:
    """``ramp(q0, delta, duration, n=21)``: a straight joint-space move from ``q0`` by ``delta``."""
    return _ramp
