"""`cell run` under PackML with the production log: operator commands, hold and resume, faults, records."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from cell.cli import main
from cell.runtime.control import CellControlError, read_state, send_command
from cell.runtime.controller import CellRuntime
from cell.runtime.packml import CellStateMachine, State
from cell.runtime.production_log import LOG_PATH_ENV, ProductionLog
from cell.station import DirectStation
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from trees.loader import load_tree

pytestmark = pytest.mark.slow


def test_every_pair_and_step_goes_into_the_production_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "production.sqlite3"
    assert main(["run", "--combo", "side+side-io", "--seed", "3", "--pairs", "2", "--log", str(path),
                 "--perception", "oracle"]) == 0
    capsys.readouterr()
    with ProductionLog(path, create=False) as log:
        cycles = log.cycles()
        assert [(c.outcome, c.initial_combo, c.seed, c.shoe_type, c.box) for c in cycles] == \
            [("success", "side+side-io", 3, "sports", "sports"), ("success", "side+side-io", 4, "sports", "sports")]
        assert [s.skill for s in log.steps(cycles[0].id)] == ["place_first", "place_second"]
        assert cycles[0].robot_time_s > 0 and cycles[0].run_id == cycles[1].run_id


def _wait_for(session: Any, keys: KeySpace, predicate: Any, timeout: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    state: dict[str, Any] = {}
    while time.monotonic() < deadline:
        try:
            state = read_state(session, keys, timeout=0.5)
        except CellControlError:  # the controller is still starting its station
            continue
        if predicate(state):
            return state
        time.sleep(0.02)
    raise AssertionError(f"cell state not reached within {timeout} s; last: {state}")


def test_an_operator_starts_holds_and_unholds_the_cell_the_pair_resumes_and_the_next_order_follows(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    endpoint = free_loopback_endpoint()
    log_path = tmp_path / "log.sqlite3"
    result: list[int] = []
    argv = ["run", "--combo", "side+bottom", "--seed", "1", "--time-scale", "4", "--control", endpoint,
            "--wait-s", "30", "--log", str(log_path), "--json", "--exit-on-stop"]
    runner = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    runner.start()
    keys = KeySpace()
    session = open_session(loopback_config(connect=[endpoint]))
    try:
        state = _wait_for(session, keys, lambda s: s["state"] == "Stopped", 20.0)
        assert sorted(state["allowed_commands"]) == ["abort", "reset"]  # nothing moves before an operator says so
        assert send_command(session, keys, "start")["ok"] is False
        assert send_command(session, keys, "reset")["ok"]
        _wait_for(session, keys, lambda s: s["state"] == "Idle", 10.0)
        assert send_command(session, keys, "start")["ok"]
        _wait_for(session, keys, lambda s: s["state"] == "Execute" and s["step"] == "Place first", 20.0)
        assert send_command(session, keys, "hold")["ok"]
        held = _wait_for(session, keys, lambda s: s["state"] == "Held", 10.0)
        assert held["may_tick_tree"] is False
        assert send_command(session, keys, "unhold")["ok"]
        _wait_for(session, keys, lambda s: s["state"] == "Complete", 30.0)  # the pair resumed and packed
        time.sleep(0.3)
        assert runner.is_alive()  # a machine on a line waits in Complete for the next order
        assert send_command(session, keys, "reset")["ok"]
        _wait_for(session, keys, lambda s: s["state"] == "Idle", 10.0)
        assert send_command(session, keys, "start")["ok"]  # the next order: one more pair
        _wait_for(session, keys, lambda s: s["state"] == "Complete", 30.0)
        assert send_command(session, keys, "stop")["ok"]  # --exit-on-stop: the controller ends at Stopped
        runner.join(timeout=30.0)
    finally:
        session.close()
        runner.join(timeout=30.0)
    assert not runner.is_alive() and result == [0]
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2  # one JSON object per pair: the pair held and resumed ended once, then the next order's
    first, second = (json.loads(line) for line in out)
    assert first["success"] and [i["state"] for i in first["interruptions"]] == ["Held"]
    assert second["success"] and second["seed"] == 2 and not second["interruptions"]
    with ProductionLog(log_path, create=False) as log:
        cycle, after = log.cycles()  # one cycle for the held pair, not a lost one and a new one
        skills = [s.skill for s in log.steps(cycle.id)]
    assert cycle.outcome == "success" and skills.index("hold") < skills.index("resume")
    assert after.outcome == "success" and after.run_id == cycle.run_id


class _ProtectiveStopOnSecondSkill:
    """Skills that trip the arm's protective stop when the second skill starts (a fault mid-pair)."""

    def __init__(self, skills: Any, arm: Any) -> None:
        self.skills, self.arm, self.started = skills, arm, 0
        self.gripper = skills.gripper

    def plan(self, *args: Any) -> Any:
        return self.skills.plan(*args)

    def home(self, *args: Any, **kwargs: Any) -> float:
        return float(self.skills.home(*args, **kwargs))

    def start(self, plan: Any) -> Any:
        self.started += 1
        if self.started == 2:
            self.arm.protective_stop()
        return self.skills.start(plan)


def test_a_protective_stop_halts_the_pair_and_holds_the_cell() -> None:
    station = DirectStation.create("sports", "sports", seed=1)
    station.skills = _ProtectiveStopOnSecondSkill(station.skills, station.station.arm)  # type: ignore[assignment]
    machine = CellStateMachine()
    try:
        runtime = CellRuntime(station, load_tree("sports"), machine, quiet=True)
        summaries = runtime.run(2, "side+bottom", 1)
    finally:
        station.close()
    assert len(summaries) == 1 and summaries[0]["success"] is False
    assert "protective_stop" in summaries[0]["failure"] and "protective_stop" in summaries[0]["halt_reason"]
    assert machine.state is State.HELD and machine.last_fault is not None
    assert runtime.end_reason is not None and "Held" in runtime.end_reason


def test_cell_run_logs_every_pair_by_default_and_no_log_records_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    default = tmp_path / "state" / "production.sqlite3"
    monkeypatch.setenv(LOG_PATH_ENV, str(default))
    argv = ["run", "--in-process", "--perception", "oracle", "--combo", "side+side-io", "--seed", "3"]
    assert main(argv) == 0
    assert f"production log {default}" in capsys.readouterr().out
    with ProductionLog(default, create=False) as log:
        assert [(c.outcome, c.seed) for c in log.cycles()] == [("success", 3)]
    elsewhere = tmp_path / "other.sqlite3"
    monkeypatch.setenv(LOG_PATH_ENV, str(elsewhere))
    assert main([*argv, "--no-log"]) == 0
    assert not elsewhere.exists() and "production log" not in capsys.readouterr().out
    assert main([*argv, "--no-log", "--log", str(elsewhere)]) == 2
    assert "--no-log and --log contradict" in capsys.readouterr().err


def test_changeover_in_idle_takes_a_valid_tree_for_the_next_order_and_refuses_a_bad_one_by_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cell.runtime.control import send_order
    from trees.loader import DATA_DIR

    good = tmp_path / "sports_gentle.yaml"  # a new tree file for the same shoes, beside the library it includes
    sports = (DATA_DIR / "sports.yaml").read_text(encoding="utf-8")
    good.write_text(sports.replace("speed_scale: 1.0", "speed_scale: 0.6"), encoding="utf-8")
    (tmp_path / "packing.yaml").write_text((DATA_DIR / "packing.yaml").read_text(encoding="utf-8"), encoding="utf-8")
    broken = tmp_path / "broken.yaml"
    broken.write_text("version: 1\nshoe_type: sports\nroot:\n  kind: NoSuchBehaviour\n", encoding="utf-8")
    endpoint = free_loopback_endpoint()
    result: list[int] = []
    argv = ["run", "--combo", "side+side-io", "--seed", "3", "--perception", "oracle", "--control", endpoint,
            "--wait-s", "30", "--json", "--exit-on-stop", "--no-log"]
    runner = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    runner.start()
    keys = KeySpace()
    session = open_session(loopback_config(connect=[endpoint]))
    try:
        _wait_for(session, keys, lambda s: s["state"] == "Stopped", 20.0)
        refused = send_order(session, keys, str(good))
        assert not refused["ok"] and "chosen in Idle; the cell is Stopped" in refused["error"]
        assert send_command(session, keys, "reset")["ok"]
        _wait_for(session, keys, lambda s: s["state"] == "Idle", 10.0)
        bad = send_order(session, keys, str(broken))
        assert not bad["ok"] and f"{broken}:1: missing 'params'" in bad["error"]  # file:line of the first problem
        other = send_order(session, keys, "sandal")
        assert not other["ok"] and "for 'sandal' shoes but the simulated station holds 'sports'" in other["error"]
        taken = send_order(session, keys, str(good))
        assert taken["ok"] and str(good) in taken["taken"]
        assert send_command(session, keys, "start")["ok"]
        _wait_for(session, keys, lambda s: s["state"] == "Complete", 30.0)
        assert send_command(session, keys, "stop")["ok"]
        runner.join(timeout=30.0)
    finally:
        session.close()
        runner.join(timeout=30.0)
    assert not runner.is_alive() and result == [0]
    (summary,) = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert summary["success"] and summary["tree"] == str(good)  # the order ran the tree chosen in Idle
