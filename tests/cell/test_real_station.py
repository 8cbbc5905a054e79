"""`cell devices --config` and `cell doctor --config` on the real drivers, pointed at a fake UR controller.

The devices process serves the UR5e and its gripper on the same keys and schemas as the simulated
ones: the controller's own zenoh clients (ZenohArm, ZenohGripper) drive them here, and the fake robot
(its control socket, not the driver) says what moved. The doctor reads each device and names what to
do about each failure; a robot whose ports accept and never answer is reported, not waited on forever.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hal.interfaces import CommandRefusedError
from hal.messages import ArmMode, GripperCommand
from hal.transport.clients import ZenohArm, ZenohGripper
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from skills.trajectory import plan_joint_move
from tests.devices import REAL_DEVICES_COMMAND, REPO, DeviceFactory
from tests.hal.drivers.fake_ur_fixture import FAKE_HOST, FakeUR, require_ur_rtde
from tests.waiting import wait_until

FakeFactory = Callable[..., FakeUR]

pytestmark = pytest.mark.usefixtures("ur_rtde_available")


@pytest.fixture
def ur_rtde_available() -> None:
    require_ur_rtde()


def _station(tmp_path: Path, endpoint: str, *, serial: str | None = None, realsense: bool = False) -> Path:
    arm_serial = f'serial = "{serial}"\n' if serial else ""
    camera = '[realsense]\nserial = "000000000000"\nconnect_timeout_s = 1.0\n' if realsense else ""
    path = tmp_path / "station.toml"
    path.write_text(f"""[station]
simulated = false

[zenoh]
connect = ["{endpoint}"]

[arm]
host = "{FAKE_HOST}"
{arm_serial}speed_fraction = 0.5
watchdog_s = 0.5
connect_timeout_s = 20.0
probe_timeout_s = 1.0

[gripper]
close_valve = "tool:0"
open_valve = "tool:1"
settle_s = 0.05

{camera}""", encoding="utf-8")
    return path


def test_the_controller_drives_the_real_drivers_over_the_same_keys(
        tmp_path: Path, fake_ur_factory: FakeFactory, device_process: DeviceFactory) -> None:
    fake = fake_ur_factory("--serial", "20235500007")
    endpoint = free_loopback_endpoint()
    devices = device_process(None, "--config", str(_station(tmp_path, endpoint, serial="20235500007")),
                             "--devices", "arm,gripper", command=REAL_DEVICES_COMMAND, ready_timeout=60.0)
    assert "arm, gripper of shoepack/cell0" in devices.ready_line and "serial 20235500007" in devices.ready_line
    keys = KeySpace("cell0")
    with open_session(loopback_config(connect=[endpoint])) as session:
        arm, gripper = ZenohArm(session, keys, timeout=5.0), ZenohGripper(session, keys, timeout=5.0)
        with arm, gripper:
            assert arm.wait_for_device(20.0) and gripper.wait_for_device(20.0)
            state = arm.read_state()
            assert state.mode is ArmMode.IDLE and np.allclose(state.q, fake.status()["q"], atol=1e-4)
            q0 = np.array(state.q)
            target = q0 + np.array([0.2, -0.1, 0.1, 0.0, 0.2, 0.0])
            final = arm.execute(plan_joint_move(q0, target, speed_scale=0.3), timeout=30.0)
            assert np.allclose(final.q, target, atol=3e-3) and np.allclose(fake.status()["q"], target, atol=3e-3)
            slow = plan_joint_move(target, target + np.array([0, 0, 0, 0, 0, 0.6]), speed_scale=0.1)
            assert slow.duration > 1.0  # longer than the 0.5 s watchdog: only the controller's heartbeats keep it going
            arm.execute(slow, timeout=30.0)
            target = np.array(slow.points[-1].q)
            with pytest.raises(CommandRefusedError, match="over the station's limit"):  # speed_fraction 0.5
                arm.execute(plan_joint_move(target, target + np.array([0, 0, 0, 0, 0, 1.0]), speed_scale=1.0),
                            timeout=30.0)
            assert gripper.command(GripperCommand(close=True), timeout=5.0).closed
            assert fake.status()["digital_output_bits"] & (1 << 16)
            assert not gripper.command(GripperCommand(close=False), timeout=5.0).closed
            fake.set_wrench([1.0, -2.0, 30.0, 0.1, 0.2, -0.3])
            wait_until(lambda: arm.read_state().wrench == (1.0, -2.0, 30.0, 0.1, 0.2, -0.3), "arm/state shows the TCP wrench")
            fake.protective_stop()
            wait_until(lambda: arm.read_state().mode is ArmMode.PROTECTIVE_STOP, "arm/state shows the robot's protective stop")
            assert (arm.read_state().safety_bits or 0) & (1 << 2)  # UR's safety status bit 2: protective stop
            arm.reset()
            assert arm.read_state_since(time.time(), timeout=5.0).mode is ArmMode.IDLE
    assert devices.stop() == 0


def test_a_device_that_does_not_connect_stops_the_devices_process_with_the_reason(
        tmp_path: Path, fake_ur_factory: FakeFactory) -> None:
    fake_ur_factory("--serial", "20235500001")
    station = _station(tmp_path, free_loopback_endpoint(), serial="20235500002")
    done = subprocess.run([*REAL_DEVICES_COMMAND, "--config", str(station), "--devices", "arm"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert "serial number '20235500001'" in done.stderr and "cell doctor" in done.stderr


def test_a_simulated_station_file_is_not_served_as_real_devices(tmp_path: Path) -> None:
    path = tmp_path / "sim.toml"
    path.write_text("[station]\nsimulated = true\n", encoding="utf-8")
    done = subprocess.run([*REAL_DEVICES_COMMAND, "--config", str(path)], cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and "cell devices --sim" in done.stderr


def _doctor(station: Path, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cell", "doctor", "--config", str(station)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_the_doctor_checks_each_device_and_names_the_next_step(tmp_path: Path, fake_ur_factory: FakeFactory) -> None:
    require_pyrealsense2_or_skip()
    fake_ur_factory("--serial", "20235500003")
    done = _doctor(_station(tmp_path, free_loopback_endpoint(), realsense=True))
    rows = done.stdout
    assert done.returncode == 1, rows  # no camera here: that row fails
    assert _row(rows, "arm", "RTDE port 30004").startswith("ok")
    assert _row(rows, "arm", "identity").startswith("ok") and "20235500003" in rows
    assert _row(rows, "arm", "serial").startswith("warn") and 'serial = "20235500003"' in rows
    assert _row(rows, "arm", "robot and safety mode").startswith("ok")
    assert _row(rows, "arm", "control script").startswith("ok")
    assert _row(rows, "arm", "state stream").startswith("ok")
    assert _row(rows, "gripper", "outputs").startswith("ok")
    assert _row(rows, "camera", "connect").startswith("FAIL") and "-> plug the D415" in rows
    assert _row(rows, "camera", "extrinsics").startswith("warn")
    assert "check(s) failed" in rows


def test_the_doctor_reports_a_robot_that_accepts_and_never_answers(tmp_path: Path,
                                                                   fake_ur_factory: FakeFactory) -> None:
    fake_ur_factory("--mute")
    done = _doctor(_station(tmp_path, free_loopback_endpoint()), timeout=60.0)  # hang guard: raises if it blocks
    rows = done.stdout
    assert done.returncode == 1
    assert _row(rows, "arm", "RTDE port 30004").startswith("FAIL") and "did not answer within 1 s" in rows
    assert "-> check the cable" in rows and _row(rows, "arm", "connect").startswith("skip")


def _row(table: str, device: str, check: str) -> str:
    """The status and detail of one row of the doctor's table."""
    for line in table.splitlines():
        parts = line.split(None, 1)
        if len(parts) == 2 and parts[0] == device and parts[1].startswith(check + " "):
            return parts[1][len(check):].strip()
    raise AssertionError(f"no row {device} / {check} in:\n{table}")


def require_pyrealsense2_or_skip() -> None:
    from tests.hal.drivers.realsense_fixtures import require_pyrealsense2

    require_pyrealsense2()
