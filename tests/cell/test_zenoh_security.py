"""The production zenoh templates (config/zenoh/) enforce TLS, user/password auth and the ACL, on loopback.

A throwaway CA and certificates are made with the openssl command line in a tmp dir. The router runs
config/zenoh/router.json5 and every client config/zenoh/client.json5, with only the deployment values
(endpoint, certificate paths, user dictionary, passwords) overridden: the access-control policy under
test is the template's own.
"""

from __future__ import annotations

import json
import queue
import re
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
import zenoh

from cell.cli import main
from cell.runtime.control import CellControlError, CellControlServer, read_state, send_command, send_order
from cell.runtime.packml import CellStateMachine, State
from hal.transport.config import free_loopback_port
from hal.transport.keys import KeySpace
from tests.waiting import wait_until

if TYPE_CHECKING:
    from tests.devices import DeviceFactory

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
TEMPLATES = ROOT / "config" / "zenoh"
PRODUCTION_ZENOH = ROOT / "config" / "station" / "production-zenoh.json5"
KEYS = KeySpace("cell0")
SECURED = KeySpace("cell1")
"""The cell of the test that runs the real processes behind the router."""
ROLES = ("controller", "arm", "gripper", "operator")
OTHER_ROLES = ("simulator",)
"""Roles with a certificate and a password that the fake-device fixture does not open a session for."""
PASSWORDS = {"controller": "pw-controller-1", "arm": "pw-arm-2", "gripper": "pw-gripper-3",
             "operator": "pw-operator-4", "router": "pw-router-5", "simulator": "pw-simulator-6"}
CONNECT_TIMEOUT_MS = 1000


def _openssl(*args: str, cwd: Path) -> None:
    exe = shutil.which("openssl")
    assert exe is not None, "the security test needs the openssl command line to make throwaway certificates"
    subprocess.run([exe, *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def _make_ca(d: Path, name: str) -> None:
    _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2", "-subj", f"/CN={name}", cwd=d)


def _make_cert(d: Path, ca: str, cn: str, out: str) -> None:
    (d / f"{out}.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
                                  "keyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n")
    _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", f"{out}.key", "-out", f"{out}.csr", "-subj", f"/CN={cn}", cwd=d)
    _openssl("x509", "-req", "-in", f"{out}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key", "-CAcreateserial",
             "-out", f"{out}.pem", "-days", "2", "-extfile", f"{out}.ext", cwd=d)


@dataclass
class Station:
    tls: Path
    endpoint: str

    def client_config(self, user: str | None, password: str | None, cert: str | None = None,
                      ca: str = "ca") -> zenoh.Config:
        c = zenoh.Config.from_file(str(TEMPLATES / "client.json5"))
        c.insert_json5("connect/endpoints", json.dumps([self.endpoint]))
        c.insert_json5("connect/timeout_ms", str(CONNECT_TIMEOUT_MS))
        c.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(self.tls / f"{ca}.pem")))
        if cert is None:
            c.insert_json5("transport/link/tls/connect_certificate", "null")
            c.insert_json5("transport/link/tls/connect_private_key", "null")
        else:
            c.insert_json5("transport/link/tls/connect_certificate", json.dumps(str(self.tls / f"{cert}.pem")))
            c.insert_json5("transport/link/tls/connect_private_key", json.dumps(str(self.tls / f"{cert}.key")))
        c.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
        return c

    def open(self, role: str, *, password: str | None = None, cert: str | None = None) -> zenoh.Session:
        return zenoh.open(self.client_config(role, password or PASSWORDS[role], cert or role))


@pytest.fixture(scope="module")
def station(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Station]:
    d = tmp_path_factory.mktemp("tls")
    _make_ca(d, "ca")
    _make_ca(d, "rogue-ca")
    _make_cert(d, "ca", "router", "router")
    for role in ROLES + OTHER_ROLES:
        _make_cert(d, "ca", role, role)
    _make_cert(d, "rogue-ca", "controller", "rogue-controller")
    (d / "users.txt").write_text("".join(f"{r}:{PASSWORDS[r]}\n" for r in ROLES + OTHER_ROLES))
    endpoint = f"tls/127.0.0.1:{free_loopback_port()}"
    rc = zenoh.Config.from_file(str(TEMPLATES / "router.json5"))
    rc.insert_json5("listen/endpoints", json.dumps([endpoint]))
    for key, value in (("root_ca_certificate", "ca.pem"), ("listen_certificate", "router.pem"),
                       ("listen_private_key", "router.key")):
        rc.insert_json5(f"transport/link/tls/{key}", json.dumps(str(d / value)))
    rc.insert_json5("transport/auth/usrpwd", json.dumps(
        {"user": "router", "password": PASSWORDS["router"], "dictionary_file": str(d / "users.txt")}))
    router = zenoh.open(rc)
    try:
        yield Station(d, endpoint)
    finally:
        router.close()


@dataclass
class FakeDevices:
    """Raw arm and gripper endpoints that count every request that reaches them."""

    session_arm: zenoh.Session
    session_gripper: zenoh.Session
    arrived: queue.SimpleQueue[tuple[str, str, bytes]] = field(default_factory=queue.SimpleQueue)
    declared: list[Any] = field(default_factory=list)

    def start(self) -> FakeDevices:
        def on_query(q: zenoh.Query) -> None:  # replies at once: the test's device does no work
            body = b"" if q.payload is None else q.payload.to_bytes()
            self.arrived.put(("query", str(q.key_expr), body))
            q.reply(q.key_expr, b'{"schema":"shoepack.reply/1","ok":true}')

        def on_put(s: zenoh.Sample) -> None:
            self.arrived.put(("put", str(s.key_expr), s.payload.to_bytes()))

        for key in (KEYS.arm_execute, KEYS.arm_stop):
            self.declared.append(self.session_arm.declare_queryable(key, on_query))
        self.declared.append(self.session_arm.declare_subscriber(KEYS.arm_stop, on_put))
        self.declared.append(self.session_gripper.declare_queryable(KEYS.gripper_command, on_query))
        self.declared.append(self.session_gripper.declare_subscriber(KEYS.gripper_command, on_put))
        self.declared.append(self.session_arm.liveliness().declare_token(KEYS.alive("arm")))
        return self

    def drain(self) -> list[tuple[str, str, bytes]]:
        out = []
        while True:
            try:
                out.append(self.arrived.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        for d in self.declared:
            d.undeclare()


def _replies(session: zenoh.Session, key: str, payload: bytes, timeout: float = 1.0) -> list[bytes]:
    return [r.ok.payload.to_bytes() for r in session.get(key, payload=payload, timeout=timeout) if r.ok]


@pytest.fixture(scope="module")
def cell(station: Station) -> Iterator[dict[str, Any]]:
    sessions = {role: station.open(role) for role in ROLES}
    devices = FakeDevices(sessions["arm"], sessions["gripper"]).start()
    machine = CellStateMachine()
    server = CellControlServer(sessions["controller"], machine, KEYS).start()
    try:
        # declarations travel through the router: wait until routed
        wait_until(lambda: _replies(sessions["controller"], KEYS.arm_execute, b"ping", timeout=0.5),
                   "the controller reaching the arm through the router", timeout=10.0, poll_s=0.0)
        devices.drain()
        yield {"sessions": sessions, "devices": devices, "machine": machine}
    finally:
        server.close()
        devices.close()
        for s in sessions.values():
            s.close()


def test_controller_may_command_the_arm_and_gripper(cell: dict[str, Any]) -> None:
    ctrl: zenoh.Session = cell["sessions"]["controller"]
    devices: FakeDevices = cell["devices"]
    assert _replies(ctrl, KEYS.arm_execute, b"trajectory") == [b'{"schema":"shoepack.reply/1","ok":true}']
    assert _replies(ctrl, KEYS.gripper_command, b"close")
    ctrl.put(KEYS.arm_stop, b"stop now")
    deadline = time.monotonic() + 5.0
    got: list[tuple[str, str, bytes]] = []
    while len(got) < 3 and time.monotonic() < deadline:
        got += devices.drain()
        time.sleep(0.02)
    assert sorted(got) == sorted([("query", KEYS.arm_execute, b"trajectory"),
                                  ("query", KEYS.gripper_command, b"close"),
                                  ("put", KEYS.arm_stop, b"stop now")])


def _attack(session: zenoh.Session) -> list[bytes]:
    """Everything a client might try to move the arm or the gripper; returns the replies it got."""
    replies: list[bytes] = []
    for key in (KEYS.arm_execute, KEYS.arm_stop, KEYS.gripper_command, "shoepack/cell0/**", "shoepack/**",
                "shoepack/*/arm/*", "**"):
        replies += _replies(session, key, b"attack", timeout=0.5)
    for key in (KEYS.arm_stop, KEYS.gripper_command, "shoepack/cell0/**"):
        session.put(key, b"attack")
    return replies


def test_operator_cannot_reach_the_arm_but_may_command_the_cell(cell: dict[str, Any]) -> None:
    op: zenoh.Session = cell["sessions"]["operator"]
    devices: FakeDevices = cell["devices"]
    devices.drain()
    assert _attack(op) == []
    # the operator's own path works: a PackML command to the controller, through the same router
    reply = send_command(op, KEYS, "reset", timeout=5.0)
    assert reply["ok"] is True and cell["machine"].state is State.RESETTING
    time.sleep(0.5)  # anything the router had let through would have arrived by now
    assert devices.drain() == []


def test_a_device_cannot_command_another_device(cell: dict[str, Any]) -> None:
    arm: zenoh.Session = cell["sessions"]["arm"]
    devices: FakeDevices = cell["devices"]
    devices.drain()
    assert _replies(arm, KEYS.gripper_command, b"close", timeout=0.5) == []
    arm.put(KEYS.gripper_command, b"close")
    time.sleep(0.5)
    assert [a for a in devices.drain() if a[1] == KEYS.gripper_command] == []


def test_stolen_password_without_the_controller_certificate(station: Station, cell: dict[str, Any]) -> None:
    devices: FakeDevices = cell["devices"]
    thief = station.open("controller", cert="operator")  # the controller's password, the operator's cert
    try:
        devices.drain()
        assert _attack(thief) == []
        time.sleep(0.5)
        assert devices.drain() == []
    finally:
        thief.close()


@pytest.mark.parametrize(("user", "password", "cert", "ca"), [
    (None, None, "operator", "ca"),  # no credentials
    ("operator", "wrong-password", "operator", "ca"),  # wrong password
    ("intruder", "whatever", "operator", "ca"),  # unknown user
    ("controller", PASSWORDS["controller"], None, "ca"),  # no client certificate (mTLS)
    ("controller", PASSWORDS["controller"], "rogue-controller", "ca"),  # certificate from another CA
    ("controller", PASSWORDS["controller"], "controller", "rogue-ca"),  # does not trust the router's CA
])
def test_connection_refused(station: Station, cell: dict[str, Any], user: str | None, password: str | None,
                            cert: str | None, ca: str) -> None:
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(station.client_config(user, password, cert, ca)).close()


def test_plain_tcp_is_not_served(station: Station) -> None:
    c = zenoh.Config.from_file(str(TEMPLATES / "client.json5"))
    c.insert_json5("connect/endpoints", json.dumps([station.endpoint.replace("tls/", "tcp/")]))
    c.insert_json5("connect/timeout_ms", str(CONNECT_TIMEOUT_MS))
    c.insert_json5("transport/link/protocols", '["tcp"]')
    c.insert_json5("transport/link/tls", "{}")
    c.insert_json5("transport/auth/usrpwd", json.dumps({"user": "controller", "password": PASSWORDS["controller"]}))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(c).close()


# ------------------------------------------------------------------ the real processes behind the router


def _deployed(template: Path, out: Path, station: Station, role: str) -> Path:
    """``template`` with only the deployment values replaced: the router endpoint, certificate paths, password."""
    text = template.read_text(encoding="utf-8")
    assert "tls/shoepack-router:7447" in text and "/etc/shoepack/tls/" in text, f"{template.name}: placeholders"
    text = text.replace("tls/shoepack-router:7447", station.endpoint).replace("/etc/shoepack/tls/", f"{station.tls}/")
    text, passwords = re.subn(r'password: "CHANGE-ME[^"]*"', f'password: "{PASSWORDS[role]}"', text)
    assert passwords == 1, f"{template.name}: one password placeholder expected, found {passwords}"
    out.write_text(text.replace("ROLE", role), encoding="utf-8")
    return out


def _await_state(operator: zenoh.Session, name: str, controller: threading.Thread, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert controller.is_alive(), "the controller ended"
        try:
            if read_state(operator, SECURED, timeout=1.0)["state"] == name:
                return
        except CellControlError:
            pass  # the controller is still connecting through the router
        time.sleep(0.02)
    raise AssertionError(f"the cell was not {name} within {timeout} s")


def test_a_pair_packs_through_the_router_with_the_arm_watchdog_on_and_spoofing_is_refused(
        station: Station, tmp_path: Path, capsys: pytest.CaptureFixture[str], device_process: DeviceFactory) -> None:
    # Its own cell id: the fake devices of the module's `cell` fixture answer on cell0.
    # The simulated station (one process: arm, gripper, camera, sim control) and the controller each run
    # the shipped templates; real time x2 so motions outlast the 0.5 s watchdog: without the controller's
    # heartbeat reaching the arm through the router, the first long motion ends in a protective stop.
    devices_config = _deployed(TEMPLATES / "client.json5", tmp_path / "simulator.json5", station, "simulator")
    controller_config = _deployed(PRODUCTION_ZENOH, tmp_path / "controller.json5", station, "controller")
    station_toml = tmp_path / "station.toml"
    station_toml.write_text(f'[station]\ncell_id = "{SECURED.cell_id}"\nsimulated = true\n\n[zenoh]\n'
                            f'config = "{controller_config.name}"\n\n[perception]\nmode = "oracle"\n\n'
                            '[timeouts]\ndevice_wait_s = 20.0\n', encoding="utf-8")
    devices = device_process(None, "--zenoh-config", str(devices_config), "--cell-id", SECURED.cell_id,
                            "--time-scale", "2", "--watchdog-s", "0.5", "--seed", "1")
    operator = station.open("operator")
    spoofer = station.open("controller")  # the controller's own identity, on a key it may not put
    seen: list[bytes] = []
    watcher = operator.declare_subscriber(SECURED.arm_state, lambda s: seen.append(s.payload.to_bytes()))
    try:
        assert "zenoh config" in devices.ready_line and "arm watchdog 0.5 s" in devices.ready_line
        for _ in range(20):
            spoofer.put(SECURED.arm_state, b'{"schema": "shoepack.arm_state/1", "spoofed": true}')
        assert _replies(operator, SECURED.arm_reset, b"", timeout=0.5) == []  # an operator cannot reach the arm
        argv = ["run", "--config", str(station_toml), "--control", "station", "--combo", "side+side-io", "--seed",
                "1", "--json", "--wait-s", "30", "--exit-on-stop"]  # PackML control through the router
        result: list[int] = []
        controller = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
        controller.start()
        for command, before in (("reset", "Stopped"), ("start", "Idle"), ("stop", "Complete")):
            _await_state(operator, before, controller, timeout=120.0)
            if command == "start":  # changeover through the router too: the operator chooses the order's tree
                assert send_order(operator, SECURED, "sports")["ok"]
            assert send_command(operator, SECURED, command, timeout=5.0)["ok"], command
        controller.join(timeout=60.0)
    finally:
        watcher.undeclare()
        spoofer.close()
        operator.close()
        assert devices.stop() == 0
    captured = capsys.readouterr()
    assert not controller.is_alive() and result == [0], captured.err[-3000:]
    summary = json.loads(captured.out.splitlines()[0])
    assert summary["success"] and summary["robot_time_s"] > 2 * 0.5  # motions longer than the watchdog's
    assert seen and not [s for s in seen if b"spoofed" in s]  # the real arm's states only
