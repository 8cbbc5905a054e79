"""The HMI's JSON API against a real PackML control server, over one in-process zenoh session.

No controller process and no browser: a :class:`CellStateMachine` served by ``CellControlServer``
is what ``cell run --control`` serves, so what the API says of it (state, guidance, commands
taken or refused with the machine's reason, nothing changed by a refusal) is the product's
behaviour. Bad input: a malformed body, an unknown command, a command not valid now, a missing
token, a flood; each refused with a reason, the state unchanged, every request in the actions log.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh
from fastapi.testclient import TestClient

from cell.hmi.app import CommandRate, create_app
from cell.hmi.feed import CellFeed
from cell.hmi.server import HmiServer, is_loopback, parse_listen, read_token
from cell.runtime.control import CellControlServer, read_state, send_command
from cell.runtime.packml import CellStateMachine, State
from hal.transport.config import free_loopback_port, loopback_config, open_session
from hal.transport.keys import KeySpace
from tests.waiting import wait_until

KEYS = KeySpace("hmi1")
TOKEN = "operator-token-for-the-tests-0123"


@dataclass
class Cell:
    session: zenoh.Session
    machine: CellStateMachine
    feed: CellFeed

    def client(self, *, token: str | None = None, rate: CommandRate | None = None) -> TestClient:
        return TestClient(create_app(self.feed, default_cell=KEYS.cell_id, token=token, rate=rate))


@pytest.fixture
def cell() -> Iterator[Cell]:
    session = open_session(loopback_config())
    machine = CellStateMachine()
    server = CellControlServer(session, machine, KEYS, period_s=0.2).start()
    feed = CellFeed(session).start()
    try:
        wait_until(lambda: feed.cell(KEYS.cell_id) is not None and feed.cell(KEYS.cell_id).state is not None,
                   "the HMI feed hearing the cell's state")
        yield Cell(session, machine, feed)
    finally:
        feed.close()
        server.close()
        session.close()


def test_state_is_the_controllers_with_mode_guidance_and_the_commands_valid_now(cell: Cell) -> None:
    with cell.client() as client:
        state = client.get("/api/state").json()
        assert state["state"] == "Stopped" and state["mode"] == "Production"
        assert state["allowed_commands"] == ["abort", "reset"]
        assert "Reset" in state["guidance"]
        assert client.get("/api/state", params={"cell": "nobody"}).status_code == 404
        assert client.get("/api/state", params={"cell": "a/b"}).status_code == 400


def test_a_command_taken_moves_the_machine_and_the_page_hears_the_new_state(cell: Cell) -> None:
    with cell.client() as client:
        reply = client.post("/api/command", json={"command": "reset"})
        assert reply.status_code == 200 and reply.json()["state"] == "Resetting"
        assert cell.machine.state is State.RESETTING
        cell.machine.state_complete()
        wait_until(lambda: client.get("/api/state").json()["state"] == "Idle", "the HMI showing Idle")
        assert client.get("/api/state").json()["allowed_commands"] == ["start", "stop", "abort"]


@pytest.mark.parametrize(("body", "status", "reason"), [
    (b"{not json", 400, "must be JSON"),
    (b'["start"]', 400, '"command" text'),
    (b'{"command": 3}', 400, '"command" text'),
    (b'{"command": "launch"}', 400, "unknown command 'launch'"),
    (b'{"command": "start"}', 409, "not valid in state Stopped"),
    (b'{"command": "start", "cell": "other/cell"}', 400, "cell"),
])
def test_bad_commands_are_refused_with_the_reason_and_change_nothing(cell: Cell, body: bytes, status: int,
                                                                     reason: str) -> None:
    with cell.client() as client:
        reply = client.post("/api/command", content=body, headers={"Content-Type": "application/json"})
        assert reply.status_code == status, reply.text
        assert reason in reply.json()["detail"]
        assert cell.machine.state is State.STOPPED
        if status != 400 or b"cell" not in body:
            assert client.get("/api/actions").json()[0]["status"] == status  # kept, with its outcome


def test_a_flood_of_commands_is_cut_off_before_it_reaches_the_cell(cell: Cell) -> None:
    with cell.client(rate=CommandRate(burst=3, per_s=0.01)) as client:
        statuses = [client.post("/api/command", json={"command": "hold"}).status_code for _ in range(20)]
        assert statuses[:3] == [409, 409, 409]  # sent, and refused by the machine (Hold is not valid in Stopped)
        assert set(statuses[3:]) == {429}
        assert cell.machine.state is State.STOPPED
        assert len(client.get("/api/actions").json()) == 20


def test_with_a_token_no_command_is_taken_without_it(cell: Cell) -> None:
    with cell.client(token=TOKEN) as client:
        assert client.get("/api/info").json()["token_required"] is True
        for headers in ({}, {"Authorization": "Bearer wrong-token-0000000000"}, {"Authorization": TOKEN}):
            reply = client.post("/api/command", json={"command": "reset"}, headers=headers)
            assert reply.status_code == 401 and "operator token" in reply.json()["detail"]
        assert cell.machine.state is State.STOPPED
        reply = client.post("/api/command", json={"command": "reset"}, headers={"Authorization": f"Bearer {TOKEN}"})
        assert reply.status_code == 200 and cell.machine.state is State.RESETTING


def test_no_controller_answering_is_503_not_a_hang(cell: Cell) -> None:
    ghost = KeySpace("ghost")
    publisher = cell.session.declare_publisher(ghost.cell_state)
    publisher.put(b'{"schema": "shoepack.cell_state/1", "state": "Idle", "allowed_commands": ["start"]}')
    wait_until(lambda: cell.feed.cell("ghost") is not None, "the HMI hearing the ghost cell")
    cell.feed.command_timeout_s = 0.5
    with cell.client() as client:
        reply = client.post("/api/command", json={"command": "start", "cell": "ghost"})
        assert reply.status_code == 503 and "did not answer" in reply.json()["detail"]
    publisher.undeclare()  # type: ignore[no-untyped-call]


def test_a_wildcard_command_reaches_no_cell(cell: Cell) -> None:
    """"start" to shoepack/*/cell/command would start every cell of a line: the controller refuses it."""
    wildcard = KeySpace("x")
    object.__setattr__(wildcard, "cell_id", "*")
    reply = send_command(cell.session, wildcard, "reset")
    assert reply["ok"] is False and "must name one cell" in reply["error"]
    assert cell.machine.state is State.STOPPED
    assert read_state(cell.session, KEYS)["state"] == "Stopped"


def test_the_pages_are_served(cell: Cell) -> None:
    with cell.client() as client:
        assert client.get("/", follow_redirects=False).headers["location"] == f"/cell/{KEYS.cell_id}"
        page = client.get(f"/cell/{KEYS.cell_id}")
        assert page.status_code == 200 and "HMI.cellPage()" in page.text
        assert "HMI.linePage()" in client.get("/line").text
        assert "EventSource" in client.get("/static/hmi.js").text


def test_listening_off_loopback_needs_a_token(tmp_path: Path) -> None:
    assert parse_listen("127.0.0.1:8080") == ("127.0.0.1", 8080) and is_loopback("127.0.0.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("hmi.example")
    for bad in ("8080", "host:", "host:99999"):
        with pytest.raises(ValueError, match="HOST:PORT"):
            parse_listen(bad)
    with pytest.raises(ValueError, match="not loopback: give an operator token"):
        HmiServer(loopback_config(), "0.0.0.0", 8080)
    short = tmp_path / "short.token"
    short.write_text("abc\n")
    with pytest.raises(ValueError, match="at least 16 characters"):
        read_token(short)
    good = tmp_path / "good.token"
    good.write_text(f"  {TOKEN}\n")
    assert read_token(good) == TOKEN
    with pytest.raises(ValueError, match="does not exist"):
        read_token(tmp_path / "missing.token")


def test_a_taken_port_is_refused_before_anything_says_serving(capsys: pytest.CaptureFixture[str]) -> None:
    from cell.cli import main

    with HmiServer(loopback_config(), "127.0.0.1", free_loopback_port()) as first:
        with pytest.raises(OSError, match=f"cannot listen on 127.0.0.1:{first.port}"):
            HmiServer(loopback_config(), "127.0.0.1", first.port)
        assert main(["hmi", "--listen", f"127.0.0.1:{first.port}", "--connect", "tcp/127.0.0.1:1"]) == 2
        assert f"cannot listen on 127.0.0.1:{first.port}" in capsys.readouterr().err
        with TestClient(first.app) as client:  # the first one still serves
            assert client.get("/api/info").status_code == 200
    assert main(["hmi", "--listen", "0.0.0.0:8080"]) == 2
    assert "not loopback: give an operator token" in capsys.readouterr().err
