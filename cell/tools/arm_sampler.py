"""Sampling the arm's state on a thread of its own, for the recorders (the runtime hands observers no arm states)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hal.interfaces import DeviceError
from hal.messages import JointState
from hal.robot import RobotDescription

log = logging.getLogger(__name__)


class ArmStateReader(Protocol):
    """What the sampler reads: an arm's latest state (hal.interfaces.Arm)."""

    def read_state(self) -> JointState: ...


ArmSampleSink = Callable[[JointState, NDArray[np.float64], float], None]
"""What the sampler calls with each state: the state, the flange pose (base frame) and the TCP offset (m)."""


class ArmSampler:
    """Reads the arm's state every ``period_s`` on its own thread and hands it on with its flange pose.

    A missing arm (DeviceError) is skipped quietly; any other error is logged once and sampling goes on.
    """

    def __init__(self, arm: ArmStateReader, on_sample: ArmSampleSink, period_s: float,
                 robot: RobotDescription) -> None:
        self.arm = arm
        self.on_sample = on_sample
        self.period_s = period_s
        self.robot = robot
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mcap-arm-sampler", daemon=True)
        self._failed = False

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)
            if self._thread.is_alive():
                log.warning("the arm sampler did not end within %.1f s (a read of the arm's state hangs)", timeout)

    def _run(self) -> None:
        data = self.robot.create_data()  # a pinocchio workspace per thread
        while not self._stop.is_set():
            try:
                state = self.arm.read_state()
                flange = self.robot.flange_pose(np.asarray(state.q, dtype=float), data)
                self.on_sample(state, flange, self.robot.tcp_offset)
            except DeviceError:
                pass  # no arm state now (the arm is missing): the health check reports that, not the recorder
            except Exception:
                if not self._failed:
                    self._failed = True
                    log.exception("arm sampling for the recording failed (logged once; sampling goes on)")
            self._stop.wait(self.period_s)
