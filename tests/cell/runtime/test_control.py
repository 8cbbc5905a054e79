"""The cell control server on loopback: two zenoh sessions on tcp/127.0.0.1:<free port>."""

from __future__ import annotations

import json
import queue
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
import zenoh

from cell.runtime.control import CellControlError, CellControlServer, encode_command, read_state, send_command
from cell.runtime.packml import CellStateMachine, Severity, State
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace

KEYS = KeySpace("celltest")
WAIT_S = 5.0


@dataclass
class Rig:
    machine: CellStateMachine
    server: CellControlServer
    client: zenoh.Session
    samples: queue.SimpleQueue[dict[str, Any]]
    commands: list[tuple[str, bool]]

    def next_sample(self, predicate: Any = lambda s: True, timeout: float = WAIT_S) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError("no matching cell/state sample in time")
            try:
                s = self.samples.get(timeout=remaining)
            except queue.Empty:
                continue
            if predicate(s):
                return s

    def raw(self, payload: bytes) -> dict[str, Any]:
        for reply in self.client.get(KEYS.cell_command, payload=payload, timeout=WAIT_S):
            assert reply.ok is not None
            return json.loads(reply.ok.payload.to_bytes())  # type: ignore[no-any-return]
        raise AssertionError("no reply")


@pytest.fixture
def rig() -> Iterator[Rig]:
    endpoint = free_loopback_endpoint()
    server_session = open_session(loopback_config(listen=[endpoint]))
    client = open_session(loopback_config(connect=[endpoint]))
    machine = CellStateMachine()
    commands: list[tuple[str, bool]] = []
    server = CellControlServer(server_session, machine, KEYS, period_s=0.2,
                               on_command=lambda name, r: commands.append((name, r.ok)))
    samples: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
    sub = client.declare_subscriber(KEYS.cell_state, lambda s: samples.put(json.loads(s.payload.to_bytes())))
    server.start()
    try:
        r = Rig(machine, server, client, samples, commands)
        r.next_sample()  # the link is up: a periodic sample arrived
        yield r
    finally:
        server.close()
        sub.undeclare()
        client.close()
        server_session.close()


def test_valid_command_changes_state_and_publishes(rig: Rig) -> None:
    reply = send_command(rig.client, KEYS, "reset", timeout=WAIT_S)
    assert reply["ok"] is True and reply["state"] == "Resetting" and reply["command"] == "reset"
    assert rig.machine.state is State.RESETTING
    s = rig.next_sample(lambda s: s.get("cause") == "reset")
    assert s["schema"] == "shoepack.cell_state/1" and s["state"] == "Resetting" and s["previous"] == "Stopped"
    assert rig.commands == [("reset", True)]
    rig.machine.state_complete()  # the runtime finished resetting
    assert rig.next_sample(lambda s: s["state"] == "Idle")["allowed_commands"] == ["start", "stop", "abort"]
    assert send_command(rig.client, KEYS, "start", timeout=WAIT_S)["state"] == "Starting"


def test_invalid_command_refused_and_nothing_changes(rig: Rig) -> None:
    reply = send_command(rig.client, KEYS, "start", timeout=WAIT_S)
    assert reply["ok"] is False and reply["state"] == "Stopped"
    assert "'start' is not valid in state Stopped" in reply["error"]
    assert rig.machine.state is State.STOPPED and rig.commands == [("start", False)]


@pytest.mark.parametrize(("payload", "needle"), [
    (b"{not json", "not valid JSON"),
    (b"[1, 2]", "must be a JSON object"),
    (b'{"command": "hold"}', "no 'schema' field"),
    (b'{"schema": "shoepack.cell_command/2", "command": "hold"}', "unsupported schema version"),
    (b'{"schema": "shoepack.arm_state/1", "command": "hold"}', "wrong schema"),
    (b'{"schema": "shoepack.cell_command/1"}', "command: expected a command name"),
    (b'{"schema": "shoepack.cell_command/1", "command": 7}', "command: expected a command name"),
    (b'{"schema": "shoepack.cell_command/1", "command": "fly"}', "unknown command 'fly'"),
    (b'{"schema": "shoepack.cell_command/1", "command": "HOLD"}', "unknown command 'HOLD'"),
    (b'{"schema": "shoepack.cell_command/1", "command": ' + b"1" * 5000 + b"}", "5000 digits"),
    (b'{"schema": "shoepack.cell_command/1", "command": ' + b"[" * 100_000 + b"]" * 100_000 + b"}",
     "nested too deep"),
    (b"", "not valid JSON"),
])
def test_malformed_command_gets_an_error(rig: Rig, payload: bytes, needle: str) -> None:
    rig.machine.command("reset")
    reply = rig.raw(payload)
    assert reply["ok"] is False and needle in reply["error"], reply
    assert rig.machine.state is State.RESETTING


def test_flood_of_malformed_commands_keeps_serving(rig: Rig) -> None:
    for i in range(200):
        rig.client.put(KEYS.cell_command, b"\x00garbage" * (i % 5))  # puts on a queryable key: ignored
    replies = [rig.raw(b"junk %d" % i) for i in range(20)]
    assert all(r["ok"] is False for r in replies)
    assert send_command(rig.client, KEYS, "reset", timeout=WAIT_S)["ok"] is True


def test_fault_and_step_are_published(rig: Rig) -> None:
    rig.machine.command("reset")
    rig.machine.state_complete()
    rig.machine.command("start")
    rig.machine.state_complete()
    rig.machine.set_step("topple_side")
    s = rig.next_sample(lambda s: s["step"] == "topple_side")
    assert s["state"] == "Execute" and s["may_tick_tree"] is True
    rig.machine.fault("arm protective stop", Severity.PROTECTIVE, source="arm")
    s = rig.next_sample(lambda s: s["state"] == "Holding")
    assert s["last_fault"]["reason"] == "arm protective stop" and s["last_fault"]["severity"] == "protective"
    assert s["may_tick_tree"] is False and s["cause"] == "fault"
    state = read_state(rig.client, KEYS, timeout=WAIT_S)
    assert state["state"] == "Holding" and state["last_fault"]["source"] == "arm"


def test_state_published_periodically_without_change(rig: Rig) -> None:
    first = rig.next_sample()
    second = rig.next_sample()
    assert second["seq"] > first["seq"] and second["state"] == first["state"] == "Stopped"


def test_no_controller_is_an_error() -> None:
    with (open_session(loopback_config()) as lonely,
          pytest.raises(CellControlError, match="no cell controller answered")):
        send_command(lonely, KEYS, "start", timeout=0.3)


def test_server_lifecycle_misuse() -> None:
    with open_session(loopback_config()) as session:
        server = CellControlServer(session, CellStateMachine(), KEYS)
        server.close()  # close before start is harmless
        with pytest.raises(RuntimeError, match="closed"):
            server.start()
        with pytest.raises(ValueError, match="period_s"):
            CellControlServer(session, CellStateMachine(), KEYS, period_s=0)
        assert json.loads(encode_command("hold")) == {"schema": "shoepack.cell_command/1", "command": "hold"}
