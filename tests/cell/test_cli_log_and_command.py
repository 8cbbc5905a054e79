"""`cell log` and `cell command`: output, JSON, errors and exit status."""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from cell.cli import main
from cell.commands.log import parse_since
from cell.runtime.control import CellControlServer
from cell.runtime.packml import CellStateMachine, State
from cell.runtime.production_log import ProductionLog
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace

T0 = 1_750_000_000.0


@pytest.fixture
def db(tmp_path: Path) -> Path:
    path = tmp_path / "prod.sqlite3"
    clock = [T0]
    with ProductionLog(path, clock=lambda: clock[0]) as log:
        for i, (shoe, ok) in enumerate([("sneaker", True), ("sneaker", True), ("sneaker", False),
                                        ("boot", True)]):
            cid = log.begin_cycle(shoe_type=shoe, box="box-a", initial_combo="top+side", seed=i)
            log.record_step(cid, skill="pick", result="success")
            clock[0] += 900.0
            if ok:
                log.end_cycle(cid, outcome="success", robot_time_s=40.0, toppling_count=1)
            else:
                log.end_cycle(cid, outcome="failure", failure_reason="shoe slipped in transfer", retries=2)
        log.begin_cycle(shoe_type="boot", box="box-a", initial_combo="side+side-io")
        log.mark_interrupted()
    return path


def test_cell_log_prints_figures(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "--db", str(db)]) == 0
    out = capsys.readouterr().out
    assert "5 ended, 0 open" in out
    assert "pairs packed      3" in out
    assert "success rate      60.0 %" in out
    assert "pairs per hour    3.0 (over 1.00 h)" in out
    assert "shoe slipped in transfer" in out and "controller stopped before the cycle ended" in out
    assert "sneaker" in out and "66.7 %" in out and "boot" in out and "50.0 %" in out


def test_cell_log_json_since_and_last(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "--db", str(db), "--json", "--since", str(T0 + 1000.0), "--last", "2"]) == 0
    f = json.loads(capsys.readouterr().out)
    assert f["schema"] == "shoepack.production_figures/1"
    assert f["cycles"] == 3 and f["pairs_packed"] == 1 and f["outcomes"]["interrupted"] == 1
    assert [c["outcome"] for c in f["recent"]] == ["success", "interrupted"]
    assert f["recent"][0]["steps"] == [{"skill": "pick", "result": "success", "message": ""}]


def test_cell_log_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "--db", str(tmp_path / "nope.sqlite3")]) == 2
    err = capsys.readouterr().err
    assert "no production log at" in err and "`cell run` records every pair there unless given --no-log" in err
    bad = tmp_path / "bad.sqlite3"
    bad.write_text("hello" * 400)
    assert main(["log", "--db", str(bad)]) == 2
    assert "not a usable production log" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["log", "--since", "yesterday-ish"])
    assert "--since 'yesterday-ish'" in capsys.readouterr().err


def test_parse_since() -> None:
    assert parse_since("2h", now=10_000.0) == 10_000.0 - 7200.0
    assert parse_since("30m", now=10_000.0) == 10_000.0 - 1800.0
    assert parse_since("1700000000") == 1_700_000_000.0
    assert parse_since("2025-01-01T00:00:00+00:00") == 1_735_689_600.0
    with pytest.raises(argparse.ArgumentTypeError):
        parse_since("3 weeks")


@pytest.fixture
def controller() -> Iterator[tuple[str, CellStateMachine]]:
    endpoint = free_loopback_endpoint()
    session = open_session(loopback_config(listen=[endpoint]))
    machine = CellStateMachine()
    def order(tree: str) -> str:  # what the runtime does: take a known tree, refuse anything else by name
        if tree != "sandal":
            raise ValueError(f"no tree {tree!r}")
        return "the next order runs sandal.yaml (sandal shoes)"

    server = CellControlServer(session, machine, KeySpace("cell0"), on_order=order).start()
    try:
        yield endpoint, machine
    finally:
        server.close()
        session.close()


def test_cell_command(controller: tuple[str, CellStateMachine], capsys: pytest.CaptureFixture[str]) -> None:
    endpoint, machine = controller
    assert main(["command", "reset", "--connect", endpoint, "--timeout", "5"]) == 0
    assert "reset: accepted, cell is now Resetting" in capsys.readouterr().out
    assert machine.state is State.RESETTING
    assert main(["command", "start", "--connect", endpoint, "--timeout", "5"]) == 1
    assert "refused" in capsys.readouterr().err and machine.state is State.RESETTING
    assert main(["command", "status", "--connect", endpoint, "--json", "--timeout", "5"]) == 0
    assert json.loads(capsys.readouterr().out)["state"] == "Resetting"


def test_cell_command_no_controller(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["command", "hold", "--connect", free_loopback_endpoint(), "--timeout", "0.3"]) == 3
    assert "no cell controller answered" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["command", "hold", "--connect", "tcp/10.0.0.1:7447"])


def test_cell_command_order_changes_the_next_orders_tree_or_says_why_not(
        controller: tuple[str, CellStateMachine], capsys: pytest.CaptureFixture[str]) -> None:
    endpoint, _ = controller
    assert main(["command", "order", "--tree", "sandal", "--connect", endpoint, "--timeout", "5"]) == 0
    assert "order: accepted: the next order runs sandal.yaml (sandal shoes)" in capsys.readouterr().out
    assert main(["command", "order", "--tree", "clog", "--connect", endpoint, "--timeout", "5"]) == 1
    assert "cell/order refused: no tree 'clog'" in capsys.readouterr().err
    assert main(["command", "order", "--connect", endpoint]) == 2
    assert main(["command", "start", "--tree", "sandal", "--connect", endpoint]) == 2
    assert "--tree goes with 'order'" in capsys.readouterr().err
