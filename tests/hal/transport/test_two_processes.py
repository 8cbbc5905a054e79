"""`cell devices --sim` as its own process, driven by clients in this one; device presence."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
import pytest
import zenoh

from hal.interfaces import CommandRefusedError, DeviceUnavailableError
from hal.messages import ArmMode, GripperCommand
from hal.transport.clients import ZenohArm, ZenohCamera, ZenohGripper
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from tests.waiting import call_within, wait_until

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from hal.messages import JointTrajectory
    from tests.devices import DeviceFactory

pytestmark = pytest.mark.slow

LEASE_MS = 1000


@pytest.fixture
def endpoint() -> str:
    return free_loopback_endpoint()


@pytest.fixture
def client_session(endpoint: str) -> Iterator[zenoh.Session]:
    session = open_session(loopback_config(connect=[endpoint], lease_ms=LEASE_MS))
    yield session
    session.close()


def test_execute_read_state_capture_and_shut_down_across_processes(
        endpoint: str, client_session: zenoh.Session, device_process: DeviceFactory,
        ramp: Callable[..., JointTrajectory]) -> None:
    device = device_process(endpoint, "--cell-id", "twoproc")
    try:
        assert "shoepack/twoproc" in device.ready_line
        keys = KeySpace("twoproc")
        with ZenohArm(client_session, keys) as arm, ZenohGripper(client_session, keys) as gripper, \
                ZenohCamera(client_session, keys) as camera:
            assert arm.wait_for_device(10.0) and gripper.wait_for_device(10.0) and camera.wait_for_device(10.0)
            start = arm.read_state()
            delta = (0.2, 0.1, -0.1, 0.0, 0.0, 0.3)
            final = arm.execute(ramp(start.q, delta, 1.5))
            assert np.allclose(final.q, np.asarray(start.q) + delta) and final.mode is ArmMode.IDLE
            deadline = time.monotonic() + 2.0
            while not np.allclose(arm.read_state().q, final.q) and time.monotonic() < deadline:
                time.sleep(0.005)
            assert np.allclose(arm.read_state().q, final.q)
            assert gripper.command(GripperCommand(close=True)).closed
            frame = camera.read()
            assert frame.color.shape == (480, 640, 3) and frame.depth.dtype == np.uint16
            assert camera.info().intrinsics.width == 640
    finally:
        rc = device.stop()
    assert rc == 0


def test_killed_device_token_goes_and_commands_fail_fast(
        endpoint: str, client_session: zenoh.Session, device_process: DeviceFactory,
        ramp: Callable[..., JointTrajectory]) -> None:
    device = device_process(endpoint, "--lease-ms", str(LEASE_MS))
    try:
        arm = ZenohArm(client_session, KeySpace())
        arm.connect()
        assert arm.wait_for_device(10.0)
        q = arm.read_state().q
        device.kill()
        wait_until(lambda: not arm.device_present(), "the killed device's link closing", timeout=30.0, poll_s=0.005)
        with pytest.raises(DeviceUnavailableError, match="liveliness token"):  # not the motion's 100 s reply
            call_within(lambda: arm.execute(ramp(q, (0.1, 0, 0, 0, 0, 0), 100.0)), "execute to a dead device")
        with pytest.raises(DeviceUnavailableError):
            arm.read_state()  # the last state seen is stale: refused, not returned
        arm.close()
    finally:
        device.stop()


def test_hung_device_is_noticed_by_the_lease(
        endpoint: str, client_session: zenoh.Session, device_process: DeviceFactory) -> None:
    device = device_process(endpoint, "--lease-ms", str(LEASE_MS))
    try:
        arm = ZenohArm(client_session, KeySpace())
        arm.connect()
        assert arm.wait_for_device(10.0)
        os.kill(device.proc.pid, signal.SIGSTOP)  # alive but silent: only the lease can tell
        frozen = time.monotonic()
        while arm.device_present() and time.monotonic() - frozen < 30.0:  # a guard far above the 1 s lease
            time.sleep(0.01)
        assert not arm.device_present()  # only the lease can have told: the process is alive and its link open
        arm.close()
    finally:
        os.kill(device.proc.pid, signal.SIGCONT)
        device.stop()


def test_pending_execute_fails_fast_when_the_device_dies(
        endpoint: str, client_session: zenoh.Session, device_process: DeviceFactory,
        ramp: Callable[..., JointTrajectory]) -> None:
    device = device_process(endpoint, "--time-scale", "1", "--lease-ms", str(LEASE_MS))
    try:
        arm = ZenohArm(client_session, KeySpace())
        arm.connect()
        assert arm.wait_for_device(10.0)
        errors: list[Exception] = []
        q = arm.read_state().q

        def run() -> None:
            try:
                arm.execute(ramp(q, (0.5, 0, 0, 0, 0, 0), 60.0))
            except Exception as exc:
                errors.append(exc)

        runner = threading.Thread(target=run)
        runner.start()
        wait_until(lambda: arm.read_state().mode is ArmMode.MOVING, "the motion starting", timeout=30.0, poll_s=0.005)
        device.kill()
        runner.join(30.0)  # a guard: the motion's reply would take 60 s
        assert not runner.is_alive()
        assert len(errors) == 1 and isinstance(errors[0], DeviceUnavailableError)
        assert "went away" in str(errors[0]) or "query closed" in str(errors[0])
        arm.close()
    finally:
        device.stop()


def test_help_and_bad_arguments(repo_root: Path, devices_command: tuple[str, ...]) -> None:
    out = subprocess.run([*devices_command[:-1], "--help"], check=False, cwd=repo_root, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "--time-scale" in out.stdout and "--endpoint" in out.stdout
    bad = subprocess.run([*devices_command, "--endpoint", "tcp/0.0.0.0:7447"], check=False, cwd=repo_root, capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "loopback" in bad.stderr
    bad = subprocess.run([*devices_command, "--time-scale", "-1"], check=False, cwd=repo_root, capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2 and "positive" in bad.stderr


def test_the_arm_of_another_process_stops_on_its_watchdog_when_the_controller_heartbeat_stalls(
        endpoint: str, client_session: zenoh.Session, device_process: DeviceFactory,
        ramp: Callable[..., JointTrajectory]) -> None:
    device = device_process(endpoint, "--world", "empty", "--time-scale", "1", "--watchdog-s", "0.3")
    arm = ZenohArm(client_session, KeySpace())
    try:
        arm.connect()
        assert arm.wait_for_device(10.0)
        q = arm.read_state().q
        arm.execute(ramp(q, (0.05,) + (0.0,) * 5, 0.6))  # heartbeating: the motion completes
        assert arm.heartbeat_sender is not None
        arm.heartbeat_sender.pause()  # the controller falls silent
        with pytest.raises(CommandRefusedError, match="watchdog"):
            arm.execute(ramp(arm.read_state().q, (0.3,) + (0.0,) * 5, 3.0))
        assert arm.last_stop_detail is not None and "watchdog" in arm.last_stop_detail
        time.sleep(0.1)
        stopped = arm.read_state()
        assert stopped.mode is ArmMode.PROTECTIVE_STOP
        time.sleep(0.3)
        assert arm.read_state().q == stopped.q  # no motion after the stop
    finally:
        arm.close()
        device.stop()
