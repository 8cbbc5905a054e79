"""Fault injection into the simulated station: one test per fault, with the outcome and no motion after a stop."""

from __future__ import annotations

import functools
import json
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from cell.cli import main
from cell.faults import (
    LINK_DROP_S,
    CameraCheckedOracle,
    FaultInjector,
    FaultRequest,
    parse_fault,
    parse_faults,
)
from cell.runtime.controller import CellRuntime
from cell.runtime.packml import CellStateMachine, State
from cell.station import DirectStation, ZenohStation
from hal.transport.config import free_loopback_endpoint
from trees.loader import load_tree

if TYPE_CHECKING:
    from tests.devices import DeviceFactory

pytestmark = pytest.mark.slow


def _station(camera_checked: bool = False, seed: int = 1) -> DirectStation:
    station = DirectStation.create("sports", "sports", seed=seed)
    if camera_checked:
        station.perception = CameraCheckedOracle(station.camera, station.perception)  # type: ignore[assignment]
    return station


def _run(station: Any, fault: str | list[str], combo: str, seed: int = 1,
         ) -> tuple[list[dict[str, Any]], FaultInjector, CellStateMachine, CellRuntime]:
    injector = FaultInjector(parse_faults([fault] if isinstance(fault, str) else fault), seed=seed).attach(station)
    machine = CellStateMachine()
    runtime = CellRuntime(station, load_tree("sports"), machine, quiet=True, faults=injector, pair_timeout_s=60)
    try:
        summaries = runtime.run(1, combo, seed)
    finally:
        station.close()
    return summaries, injector, machine, runtime


def test_fault_names_and_steps_are_parsed_and_bad_ones_named() -> None:
    assert parse_fault("slip") == FaultRequest("slip") and parse_fault("estop@3") == FaultRequest("estop", 3)
    with pytest.raises(ValueError, match="unknown fault 'sliip'"):
        parse_fault("sliip")
    with pytest.raises(ValueError, match="whole number"):
        parse_fault("slip@two")
    with pytest.raises(ValueError, match="1-based"):
        parse_fault("slip@0")


@pytest.mark.parametrize(("fault", "combo", "seed"), [("slip", "side+side-io", 1),
                                                      ("gripper_no_close", "side+side-io", 1),
                                                      ("contact_wrong", "top+side", 3)])
def test_a_physical_fault_is_recovered_by_the_tree_with_a_retry(fault: str, combo: str, seed: int) -> None:
    summaries, injector, machine, _ = _run(_station(seed=seed), fault, combo, seed)
    assert [f.name for f in injector.fired] == [fault]
    assert summaries[0]["success"] and summaries[0]["retries"] >= 1
    assert machine.state is State.COMPLETE


def test_a_false_hold_signal_is_caught_by_the_missing_weight_and_the_pick_retried() -> None:
    summaries, injector, machine, _ = _run(_station(seed=1), "empty_grasp", "side+side-io")
    assert [f.name for f in injector.fired] == ["empty_grasp"]
    first = summaries[0]["steps"][0]
    assert (first["skill"], first["result"]) == ("place_first", "postcondition_failure")
    assert "lift the shoe" in first["message"] and "holds nothing" in first["message"]  # caught at the lift
    assert summaries[0]["success"] and machine.state is State.COMPLETE


def test_a_contact_drop_that_bounces_top_up_into_the_box_is_taken_out_and_dropped_again() -> None:
    """Seed 1: the slippery, bouncy drop leaves the second shoe top-up in the box, which no reorientation
    reaches; the tree takes it out onto the table and drops it over the rim again."""
    summaries, injector, machine, _ = _run(_station(seed=1), "contact_wrong", "top+side")
    assert [(f.name, f.skill) for f in injector.fired] == [("contact_wrong", "contact_place")]
    steps = [s["skill"] for s in summaries[0]["steps"]]
    assert steps == ["place_first", "contact_place", "take_out", "contact_place"], steps
    assert summaries[0]["success"] and machine.state is State.COMPLETE


def test_an_emergency_stop_during_a_take_out_aborts_with_no_motion_after_it() -> None:
    station = _station(seed=1)
    injector = FaultInjector(parse_faults(["contact_wrong", "estop@3"]), seed=1).attach(station)
    machine = CellStateMachine()
    runtime = CellRuntime(station, load_tree("sports"), machine, quiet=True, faults=injector, pair_timeout_s=60)
    try:
        summaries = runtime.run(1, "top+side", 1)
    finally:
        station.close()
    assert [(f.name, f.skill) for f in injector.fired] == [("contact_wrong", "contact_place"), ("estop", "take_out")]
    assert machine.state is State.ABORTED and not summaries[0]["success"]
    assert [(s["skill"], s["result"]) for s in summaries[0]["steps"]][-1] == ("take_out", "canceled")
    assert injector.motions.after(injector.stops[0][1]) == 0


def test_a_topple_overshoot_fires_at_the_topple_and_the_pair_still_packs() -> None:
    summaries, injector, machine, _ = _run(_station(), "topple_overshoot", "top+top")
    assert [(f.name, f.skill) for f in injector.fired] == [("topple_overshoot", "topple_top")]
    assert summaries[0]["success"] is True, summaries[0]["failure"]  # the closed loop absorbs the overshoot
    assert machine.state is State.COMPLETE


def _run_faults(faults: list[str], combo: str, seed: int = 1, perception: str = "oracle",
                ) -> tuple[list[dict[str, Any]], FaultInjector, CellStateMachine]:
    summaries, injector, machine, _ = _run(DirectStation.create("sports", "sports", seed=seed, perception=perception),
                                           faults, combo, seed)
    return summaries, injector, machine


@pytest.mark.parametrize("perception", ["oracle", "keypointnet"])
def test_top_shoes_that_will_not_topple_are_packed_by_two_contact_drops(perception: str) -> None:
    """Both topples of top+top fail (the finger cannot tip the shoe): the tree changes strategy, the first
    shoe goes in by a drop over wall B, the second by the drop over wall C."""
    summaries, injector, machine = _run_faults(["topple_stuck@1", "topple_stuck@2"], "top+top",
                                               perception=perception)
    assert [(f.name, f.skill) for f in injector.fired] == [("topple_stuck", "topple_top")] * 2
    steps = [(s["skill"], s["goal"]) for s in summaries[0]["steps"]]
    assert steps == [("topple_top", "missed"), ("topple_top", "missed"), ("contact_place_first", "achieved"),
                     ("contact_place", "achieved")], steps
    assert len(summaries[0]["fallbacks"]) == 1 and "over wall B" in summaries[0]["fallbacks"][0]
    assert summaries[0]["success"] and machine.state is State.COMPLETE


def test_an_emergency_stop_during_the_first_contact_drop_aborts_with_no_motion_after_it() -> None:
    summaries, injector, machine = _run_faults(["topple_stuck@1", "topple_stuck@2", "estop@3"], "top+top")
    assert [(f.name, f.skill) for f in injector.fired][-1] == ("estop", "contact_place_first")
    assert machine.state is State.ABORTED and not summaries[0]["success"]
    assert [(s["skill"], s["result"]) for s in summaries[0]["steps"]][-1] == ("contact_place_first", "canceled")
    assert injector.motions.after(injector.stops[0][1]) == 0


CAMERA_FRAME_FAULTS = ["camera_lost", "camera_black", "depth_holes", "camera_stall"]


@pytest.mark.parametrize("fault", CAMERA_FRAME_FAULTS)
def test_a_bad_or_missing_frame_is_seen_by_perception_and_the_tree_perceives_again(fault: str) -> None:
    station = _station(camera_checked=True)
    station.perception.read_timeout_s = 0.5  # type: ignore[attr-defined]  # a stall waits this long
    summaries, injector, machine, _ = _run(station, fault, "side+side-io")
    assert injector.delivered == [fault]  # the camera really failed one capture
    assert summaries[0]["success"] and machine.state is State.COMPLETE


@pytest.mark.parametrize("fault", CAMERA_FRAME_FAULTS)
def test_a_bad_or_missing_frame_through_the_camera_pipeline_is_perceived_again_and_the_pair_packs(
        fault: str) -> None:
    """The same faults through what a station runs: the camera, depth detection and KeypointNet."""
    station = DirectStation.create("sports", "sports", seed=1, perception="keypointnet")
    station.perception.read_timeout_s = 0.5  # type: ignore[attr-defined]
    summaries, injector, machine, _ = _run(station, fault, "side+side-io")
    assert injector.delivered == [fault]
    assert summaries[0]["success"] is True, summaries[0]["failure"]
    assert summaries[0]["retries"] == 0 and machine.state is State.COMPLETE  # a bad frame costs a look, not a try


def _count_resets(station: Any) -> list[str]:
    """Wrap the station's world reset: the combos it was reset to, one per new pair (never on a resume)."""
    resets: list[str] = []
    reset = station.control.reset

    def counted(combo: str, seed: int) -> Any:
        resets.append(combo)
        return reset(combo, seed)

    station.control.reset = counted
    return resets


def _stop_test(operate: Callable[..., list[dict[str, Any]]], fault: str, expect: State,
               recover: Callable[[Any, FaultInjector], None], station: Any = None) -> dict[str, Any]:
    station = station if station is not None else _station()
    injector = FaultInjector(seed=1, schedule=lambda pair: [FaultRequest(fault)] if pair == 0 else []).attach(station)
    resets = _count_resets(station)
    machine = CellStateMachine()
    runtime = CellRuntime(station, load_tree("sports"), machine, quiet=True, faults=injector, pair_timeout_s=60,
                          auto=False, wait_timeout_s=20.0)
    seen: dict[str, Any] = {}

    def on_wait(state: State) -> bool:
        if "state" in seen:
            return False
        stop_time = injector.stops[0][1]
        seen.update(state=state, fault=machine.last_fault, after_stop=injector.motions.after(stop_time))
        time.sleep(0.3)  # nothing moves while the cell waits for its operator
        seen["after_wait"] = injector.motions.after(stop_time)
        recover(station, injector)
        seen["released"] = time.monotonic()
        machine.command({State.ABORTED: "clear", State.SUSPENDED: "unsuspend"}.get(state, "unhold"))
        return True

    try:
        summaries = operate(runtime, 2, "side+side-io", 1, on_wait)
    finally:
        station.close()
    assert [f.name for f in injector.fired] == [fault] and seen["state"] is expect
    assert seen["fault"] is not None and seen["after_stop"] == 0 and seen["after_wait"] == 0
    assert machine.state is State.COMPLETE, (machine.state, machine.last_fault, runtime.end_reason)
    assert injector.motions.after(seen["released"]) > 0  # motion again only after the operator's command
    assert len(summaries) == 2 and summaries[1]["success"]
    first = summaries[0]
    if expect in (State.HELD, State.SUSPENDED):  # the same pair resumed: no world reset, one summary
        assert resets == ["side+side-io", "side+side-io"]
        assert [i["state"] for i in first["interruptions"]] == [expect.value]
        assert first["success"] is True, first["failure"]  # the resumed pair is packed from where it was left
        assert [s["skill"] for s in first["steps"]].count("resume") == 1
    else:  # an aborted pair ends (aborted); after clear, reset and start the next pair packs
        assert first["halt_reason"] and not first["success"]
    seen["summaries"] = summaries
    return seen


@pytest.fixture
def stop_test(operate: Callable[..., list[dict[str, Any]]]) -> Callable[..., dict[str, Any]]:
    """``stop_test(fault, expect, recover, station=None)``: a stop in the first of two pairs, the operator's
    recovery, and what the cell did around it (see ``_stop_test``)."""
    return functools.partial(_stop_test, operate)


def _reset_arm(station: Any, injector: FaultInjector) -> None:
    injector.reset_arm()


def test_a_protective_stop_holds_the_cell_with_no_motion_until_unhold(stop_test: Callable[..., dict[str, Any]]) -> None:
    seen = stop_test("protective_stop", State.HELD, _reset_arm)
    assert "protective stop after" in seen["fault"].reason  # what the arm said is in the fault


def test_an_emergency_stop_aborts_the_cell_with_no_motion_after_it(stop_test: Callable[..., dict[str, Any]]) -> None:
    stop_test("estop", State.ABORTED, _reset_arm)


def test_killed_devices_hold_the_cell_until_they_are_back_and_unheld(stop_test: Callable[..., dict[str, Any]]) -> None:
    def revive(station: DirectStation, injector: FaultInjector) -> None:
        assert not station.station.arm.is_connected  # still gone: the cell waited, it did not retry
        injector.revive()

    stop_test("device_killed", State.HELD, revive)


def _revive_and_check_it_waits(station: Any, injector: FaultInjector) -> None:
    injector.revive()
    time.sleep(0.2)
    assert injector.motions.after(injector.stops[0][1]) == 0  # back, yet no motion before the operator's command


@pytest.mark.parametrize("perception", ["oracle", "keypointnet"])
def test_a_camera_lost_while_nothing_moves_suspends_the_cell_and_it_waits_for_unsuspend(
        perception: str, stop_test: Callable[..., dict[str, Any]]) -> None:
    station = DirectStation.create("sports", "sports", seed=1, perception=perception)
    seen = stop_test("camera_killed", State.SUSPENDED, _revive_and_check_it_waits, station=station)
    assert seen["fault"].severity == "external" and "camera" in seen["fault"].reason


class _CameraKilledMidMotion:
    """Skills whose second skill loses the camera half-way through its motion."""

    def __init__(self, skills: Any, injector: FaultInjector) -> None:
        self.skills, self.injector, self.started = skills, injector, 0

    def start(self, plan: Any) -> Any:
        self.started += 1
        if self.started == 2:
            self.injector.actuator.at_next_motion("camera_killed")
        return self.skills.start(plan)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.skills, name)


def test_a_camera_lost_mid_motion_holds_the_cell_with_no_motion_after() -> None:
    station = _station()
    injector = FaultInjector(seed=1).attach(station)
    station.skills = _CameraKilledMidMotion(station.skills, injector)  # type: ignore[assignment]
    machine = CellStateMachine()
    held_at: list[float] = []
    machine.add_observer(lambda t: held_at.append(time.monotonic()) if t.state is State.HOLDING else None)
    runtime = CellRuntime(station, load_tree("sports"), machine, quiet=True, faults=injector, pair_timeout_s=60)
    try:
        runtime.run(1, "side+side-io", 1)
    finally:
        station.close()
    assert machine.state is State.HELD and machine.last_fault is not None
    assert machine.last_fault.severity == "protective" and "camera" in machine.last_fault.reason
    # The camera going does not stop the arm itself; the guard halts the skill at the next tick, and
    # from the hold on nothing moves.
    assert injector.stops and held_at and injector.motions.after(held_at[0]) == 0


def test_a_dropped_link_holds_the_cell_and_after_it_returns_waits_for_unhold(
        stop_test: Callable[..., dict[str, Any]]) -> None:
    def wait_for_link(station: DirectStation, injector: FaultInjector) -> None:
        deadline = time.monotonic() + LINK_DROP_S + 5.0
        while not station.station.arm.is_connected and time.monotonic() < deadline:
            time.sleep(0.05)
        assert station.station.arm.is_connected
        time.sleep(0.2)
        assert injector.motions.after(injector.stops[0][1]) == 0  # back, yet no motion before the unhold

    stop_test("link_drop", State.HELD, wait_for_link)


def test_a_controller_heartbeat_stalled_mid_motion_trips_the_arm_watchdog_and_holds_the_cell(
        stop_test: Callable[..., dict[str, Any]]) -> None:
    # Two zenoh sessions on loopback TCP: the simulated devices serve on one, the controller's clients
    # (whose heartbeat the arm's watchdog waits for) connect from the other.
    station = ZenohStation.embedded("sports", "sports", seed=1, watchdog_s=0.3)
    seen = stop_test("heartbeat_stall", State.HELD, _reset_arm, station=station)
    assert "watchdog" in seen["fault"].reason and "arm in protective_stop" in seen["fault"].reason


def test_an_unhold_right_after_the_arm_reset_is_decided_on_the_arm_state_after_the_reset(
        stop_test: Callable[..., dict[str, Any]]) -> None:
    # A slow arm/state stream (4 Hz) still shows the protective stop up to 250 ms after the operator's
    # reset; the device check after the unhold must wait for a state the arm took after it, or the
    # cell goes straight back into Held (what a loaded machine's 500 Hz stream did now and then).
    station = ZenohStation.embedded("sports", "sports", seed=1, state_rate_hz=4.0, watchdog_s=None)
    seen = stop_test("protective_stop", State.HELD, _reset_arm, station=station)
    assert "protective stop" in seen["fault"].reason


def test_a_malformed_flood_on_the_command_keys_is_refused_and_the_pair_packs() -> None:
    station = ZenohStation.embedded("sports", "sports", seed=1)
    summaries, injector, machine, _ = _run(station, "malformed_flood", "side+side-io")
    assert [f.name for f in injector.fired] == ["malformed_flood"]
    assert summaries[0]["success"] and machine.state is State.COMPLETE


def test_a_capture_flood_from_another_client_does_not_starve_the_camera_pipeline() -> None:
    station = ZenohStation.embedded("sports", "sports", seed=1, perception="keypointnet")
    summaries, injector, machine, _ = _run(station, "capture_flood", "side+side-io")
    assert [f.name for f in injector.fired] == ["capture_flood"]
    assert summaries[0]["success"] is True, summaries[0]["failure"]
    assert summaries[0]["perception_problems"] == []  # the controller's captures were never starved
    assert summaries[0]["retries"] == 0 and machine.state is State.COMPLETE


def test_malformed_flood_needs_the_zenoh_station() -> None:
    station = _station()
    try:
        with pytest.raises(ValueError, match="needs the zenoh station"):
            FaultInjector(parse_faults(["malformed_flood"])).attach(station)
    finally:
        station.close()


def test_cell_run_takes_faults_and_names_a_bad_one(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--in-process", "--perception", "oracle", "--combo", "side+side-io", "--seed", "1",
                 "--fault", "gripper_no_close"]) == 0
    assert "1 retries" in capsys.readouterr().out
    assert main(["run", "--in-process", "--fault", "nope"]) == 2
    assert "unknown fault 'nope'" in capsys.readouterr().err
    assert main(["run", "--in-process", "--perception", "oracle", "--combo", "side+side-io", "--seed", "1",
                 "--fault", "estop"]) == 1
    assert "Aborted" in capsys.readouterr().err


def test_faults_from_a_station_config_fire_in_a_simulator_of_another_process(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], device_process: DeviceFactory) -> None:
    endpoint = free_loopback_endpoint()
    device = device_process(endpoint)  # `cell devices --sim`: serves sim/fault next to the devices
    config = tmp_path / "station.toml"
    config.write_text(f'[zenoh]\nconnect = ["{endpoint}"]\n[perception]\nmode = "oracle"\n'
                      '[faults]\ninject = ["gripper_no_close"]\nseed = 3\n', encoding="utf-8")
    try:
        rc = main(["run", "--config", str(config), "--combo", "side+side-io", "--seed", "1", "--json",
                   "--fault", "camera_lost"])  # added to the config's; plain oracle never reads the camera
    finally:
        device.stop()
    summary = json.loads(capsys.readouterr().out.splitlines()[0])
    assert rc == 0 and summary["success"] and summary["retries"] >= 1  # the gripper really did not close once
    assert any(s["message"].endswith("the gripper holds nothing") for s in summary["steps"])


def test_a_fault_that_cannot_apply_to_the_configured_station_is_refused_with_the_reason(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], device_process: DeviceFactory) -> None:
    endpoint = free_loopback_endpoint()
    device = device_process(endpoint)
    config = tmp_path / "station.toml"
    config.write_text(f'[zenoh]\nconnect = ["{endpoint}"]\n[perception]\nmode = "oracle"\n', encoding="utf-8")
    try:
        rc = main(["run", "--config", str(config), "--fault", "heartbeat_stall"])
    finally:
        device.stop()
    assert rc == 2 and "heartbeat_stall needs the controller in the simulator's process" in capsys.readouterr().err


def test_each_step_says_whether_its_goal_was_achieved_apart_from_whether_its_motion_ran(
        capsys: pytest.CaptureFixture[str]) -> None:
    """A grasp that closes on nothing: the motion ran to its end, the next perception says the goal was missed."""
    assert main(["run", "--in-process", "--perception", "oracle", "--combo", "side+side-io", "--seed", "1",
                 "--fault", "gripper_no_close", "--json", "--no-log"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out.splitlines()[0])
    goals = [(s["skill"], s["result"], s.get("goal")) for s in summary["steps"]]
    assert goals[0] == ("place_first", "postcondition_failure", "missed")
    assert [g for _, _, g in goals].count("missed") == summary["retries"] == 1
    assert all(g == "achieved" for _, r, g in goals if r == "success")  # here every executed motion did its job
    assert re.search(r"place_first +executed", captured.err) and "goal missed" in captured.err
