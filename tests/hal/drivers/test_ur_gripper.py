"""The soft gripper's valves on the UR's outputs, through the real RTDEIOInterface, read back from the fake robot."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from hal.drivers.ur_arm import URArm
from hal.drivers.ur_config import DigitalOutput, GripperIOConfig, URArmConfig
from hal.drivers.ur_gripper import URGripper
from hal.interfaces import DeviceUnavailableError
from hal.messages import GripperCommand
from tests.hal.drivers.fake_ur_fixture import FAKE_HOST, FakeUR, require_ur_rtde

FakeFactory = Callable[..., FakeUR]

TOOL_0, TOOL_1, STANDARD_3 = 1 << 16, 1 << 17, 1 << 3


@pytest.fixture
def rig(fake_ur_factory: FakeFactory) -> Iterator[Callable[[GripperIOConfig], tuple[URGripper, FakeUR]]]:
    require_ur_rtde()
    arms: list[URArm] = []

    def start(config: GripperIOConfig) -> tuple[URGripper, FakeUR]:
        fake = fake_ur_factory()
        arm = URArm(URArmConfig(host=FAKE_HOST, connect_timeout_s=20.0))
        arms.append(arm)
        arm.connect()
        gripper = URGripper(config, arm.link)
        gripper.connect()
        return gripper, fake

    yield start
    for arm in arms:
        arm.close()


def test_close_and_open_switch_the_tool_valves_and_set_the_pressure(
        rig: Callable[[GripperIOConfig], tuple[URGripper, FakeUR]]) -> None:
    gripper, fake = rig(GripperIOConfig(close_valve=DigitalOutput("tool", 0), open_valve=DigitalOutput("tool", 1),
                                        pressure_output=0, pressure_volts=(1.0, 9.0), settle_s=0.05))
    state = gripper.command(GripperCommand(close=True, pressure=0.5))
    status = fake.status()
    assert state.closed and state.holding
    assert status["digital_output_bits"] & TOOL_0 and not status["digital_output_bits"] & TOOL_1
    assert status["analog_outputs"][0] == pytest.approx(5.0, abs=0.01)  # 1 V + 0.5 x (9 - 1) V
    state = gripper.command(GripperCommand(close=False))
    status = fake.status()
    assert not state.closed
    assert status["digital_output_bits"] & TOOL_1 and not status["digital_output_bits"] & TOOL_0


def test_a_standard_output_valve_without_a_vent(rig: Callable[[GripperIOConfig], tuple[URGripper, FakeUR]]) -> None:
    gripper, fake = rig(GripperIOConfig(close_valve=DigitalOutput("standard", 3), settle_s=0.0))
    assert gripper.command(GripperCommand(close=True)).closed
    assert fake.status()["digital_output_bits"] & STANDARD_3
    assert gripper.read_state().closed
    assert not gripper.command(GripperCommand(close=False)).closed
    assert not fake.status()["digital_output_bits"] & STANDARD_3


def test_the_gripper_needs_the_arms_link() -> None:
    from hal.drivers.ur_link import URLink

    gripper = URGripper(GripperIOConfig(close_valve=DigitalOutput("tool", 0)), URLink(URArmConfig(host=FAKE_HOST)))
    with pytest.raises(DeviceUnavailableError, match="the arm connects it first"):
        gripper.connect()
