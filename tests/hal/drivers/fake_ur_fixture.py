"""Fixtures that run the fake UR controller (``tests/hal/drivers/fake_ur.py``) as a process of its own.

A process, because ur_rtde's clients may block forever (holding the GIL) or crash natively: the fake must
keep serving and stay killable whatever a client does. The UR ports are fixed, so two fakes cannot share
an address: a machine-wide lock per address (``fcntl.flock`` on a file in the temp folder) is held for the
fake's lifetime, and a second fake waits for it (``LOCK_TIMEOUT_S``, then fails saying who to look for).

Use ``fake_ur`` for a default fake on 127.0.0.2, ``fake_ur_factory(*extra_args, host=...)`` for one with
arguments (``"--mute"``, ``"--serial", "20235500042"``); whatever still runs is stopped at teardown. Tests
that drive ur_rtde call ``require_ur_rtde()`` first: a skip without the library, a failure under
SHOEPACK_REQUIRE_HARDWARE_LIBS=1.
"""

from __future__ import annotations

import fcntl
import importlib
import json
import os
import selectors
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, ClassVar

import pytest

from tests.hal.drivers.realsense_fixtures import REQUIRE_ENV

REPO = Path(__file__).resolve().parents[3]
FAKE_HOST = "127.0.0.2"
UR_RTDE_MODULES = ("rtde_receive", "rtde_control", "rtde_io", "dashboard_client")
READY_TIMEOUT_S = 30.0
LOCK_TIMEOUT_S = 300.0
STOP_TIMEOUT_S = 10.0
CONTROL_TIMEOUT_S = 10.0
READY_PREFIX = "fake-ur ready control="


class FakeURError(RuntimeError):
    """The fake could not be started, or refused a control request (its message says why)."""


def require_ur_rtde() -> None:
    """ur_rtde's Python modules, or a skip with the reason; a failure instead under SHOEPACK_REQUIRE_HARDWARE_LIBS=1.

    Importing is safe in the test process; constructing a client is not (run those in a child process)."""
    try:
        for name in UR_RTDE_MODULES:
            importlib.import_module(name)
    except ImportError as exc:
        reason = f"ur_rtde cannot be imported ({exc}); install '.[hardware]'"
        if os.environ.get(REQUIRE_ENV) == "1":
            pytest.fail(f"{REQUIRE_ENV}=1 but {reason}", pytrace=False)
        pytest.skip(reason)


class HostLock:
    """The machine-wide right to run the fake on one address, for as long as it is held."""

    _held_here: ClassVar[set[str]] = set()

    def __init__(self, host: str) -> None:
        self.host = host
        self.path = Path(tempfile.gettempdir()) / f"shoepack-fake-ur-{host}.lock"
        self._fd: int | None = None

    def acquire(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for the lock; raises FakeURError when another holder keeps it."""
        if self.host in self._held_here:
            raise FakeURError(f"this test process already runs a fake UR on {self.host}: stop it first, "
                              "or start the second one on another 127.x.y.z address")
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    os.close(fd)
                    raise FakeURError(f"another process has held {self.path} for {timeout:g} s: a fake UR (or a "
                                      f"test session) on {self.host} is still running; find it with "
                                      f"`fuser {self.path}`") from None
                time.sleep(0.1)
        self._fd = fd
        self._held_here.add(self.host)

    def release(self) -> None:
        """Give the lock back; safe to call twice."""
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
            self._held_here.discard(self.host)


class FakeUR:
    """A running fake UR controller: where it listens, its test control socket, and its process."""

    def __init__(self, host: str, control_port: int, process: subprocess.Popen[bytes], lock: HostLock) -> None:
        self.host = host
        self.control_port = control_port
        self.process = process
        self._lock: HostLock | None = lock

    def hand_over_lock(self) -> HostLock | None:
        """The address's lock of a fake that was killed, for the fake that replaces it in the same test."""
        lock, self._lock = self._lock, None
        return lock

    @classmethod
    def start(cls, *extra: str, host: str = FAKE_HOST, ready_timeout: float = READY_TIMEOUT_S,
              lock_timeout: float = LOCK_TIMEOUT_S, lock: HostLock | None = None) -> FakeUR:
        """Take the address's lock (or the ``lock`` handed over by a killed fake), start ``python -m
        tests.hal.drivers.fake_ur --host HOST *extra`` and wait for its ready line; raises FakeURError when
        the lock, the start or the ready line does not come."""
        if lock is None:
            lock = HostLock(host)
            lock.acquire(lock_timeout)
        try:
            process = subprocess.Popen([sys.executable, "-m", "tests.hal.drivers.fake_ur", "--host", host, *extra],
                                       cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE)
            try:
                port = _ready_port(process, ready_timeout)
            except BaseException:
                process.kill()
                process.wait(STOP_TIMEOUT_S)
                raise
        except BaseException:
            lock.release()
            raise
        return cls(host, port, process, lock)

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def control(self, request: dict[str, Any], timeout: float = CONTROL_TIMEOUT_S) -> dict[str, Any]:
        """One request on the control socket and the fake's answer (with ``"ok"``), each socket operation
        bounded by ``timeout``; raises OSError (timeouts included) and FakeURError on a closed socket."""
        with socket.create_connection((self.host, self.control_port), timeout=timeout) as sock:
            sock.sendall(json.dumps(request).encode() + b"\n")
            answer = b""
            while not answer.endswith(b"\n"):
                chunk = sock.recv(65536)
                if not chunk:
                    raise FakeURError(f"the fake closed its control socket before answering {request}")
                answer += chunk
        reply: dict[str, Any] = json.loads(answer)
        return reply

    def _command(self, request: dict[str, Any]) -> dict[str, Any]:
        reply = self.control(request)
        if not reply.get("ok"):
            raise FakeURError(f"the fake refused {request}: {reply.get('error')}")
        return reply

    def status(self) -> dict[str, Any]:
        """Arm, program, safety, outputs, scripts, commands seen, watchdog and clients (see fake_ur's docs)."""
        return self._command({"cmd": "status"})

    def protective_stop(self) -> None:
        """Raise a protective stop: the arm freezes, safety mode 3, the program stops."""
        self._command({"cmd": "protective_stop"})

    def emergency_stop(self, pressed: bool) -> None:
        """Press (the arm powers off) or release (safety NORMAL, the arm still off) the emergency stop."""
        self._command({"cmd": "emergency_stop", "pressed": pressed})

    def set_wrench(self, wrench: Sequence[float]) -> None:
        """The wrench (fx, fy, fz, tx, ty, tz) that actual_TCP_force and ft_raw_wrench report from now on."""
        self._command({"cmd": "set_wrench", "wrench": list(wrench)})

    def drop_clients(self) -> None:
        """Reset every client connection at once, as a link loss would; the program keeps running."""
        self._command({"cmd": "drop_clients"})

    def mute(self, on: bool) -> None:
        """Stop (or resume) answering on every UR port while keeping the connections open."""
        self._command({"cmd": "mute", "on": on})

    def kill(self) -> None:
        """SIGKILL the fake, as a controller that dies mid-motion.

        The address stays this test's until teardown (or a replacement fake takes it over): ur_rtde
        reconnects by itself, and must not find another test's fake there.
        """
        if self.running:
            self.process.kill()
        self._reap(STOP_TIMEOUT_S, release=False)

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> int | None:
        """SIGTERM, SIGKILL after ``timeout`` s; returns the exit status. A no-op for one already stopped."""
        if self.running:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
        self._reap(timeout)
        return self.process.returncode

    def _reap(self, timeout: float, release: bool = True) -> None:
        try:
            self.process.wait(timeout)
        finally:
            if self.process.stdout is not None:
                self.process.stdout.close()
            if release and self._lock is not None:
                self._lock.release()


FakeURFactory = Callable[..., FakeUR]
"""The type of ``fake_ur_factory``: ``(*extra_args, host=FAKE_HOST) -> FakeUR``."""


def _ready_port(process: subprocess.Popen[bytes], timeout: float) -> int:
    """The control port from the fake's ready line; raises FakeURError if it exits or stays silent."""
    assert process.stdout is not None
    deadline = time.monotonic() + timeout
    line = b""
    with selectors.DefaultSelector() as selector:
        selector.register(process.stdout, selectors.EVENT_READ)
        while not line.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0:
                raise FakeURError(f"the fake UR printed no ready line within {timeout:g} s")
            if selector.select(timeout=left):
                chunk = os.read(process.stdout.fileno(), 4096)
                if not chunk:
                    raise FakeURError(f"the fake UR exited ({process.wait(STOP_TIMEOUT_S)}) before it was ready; "
                                      "its stderr says why")
                line += chunk
    text = line.decode().strip()
    if not text.startswith(READY_PREFIX):
        raise FakeURError(f"unexpected first line from the fake UR: {text!r}")
    return int(text.rsplit(":", 1)[1])


@pytest.fixture
def fake_ur_factory() -> Iterator[FakeURFactory]:
    """``fake_ur_factory(*extra_args, host="127.0.0.2")``: start a fake UR with those arguments and wait until
    it is ready. A test may stop or kill its fakes itself; whatever still runs is stopped at teardown."""
    started: list[FakeUR] = []

    def start(*extra: str, host: str = FAKE_HOST) -> FakeUR:
        killed = next((f for f in started if f.host == host and not f.running), None)
        fake = FakeUR.start(*extra, host=host, lock=killed.hand_over_lock() if killed is not None else None)
        started.append(fake)
        return fake

    try:
        yield start
    finally:
        for fake in reversed(started):
            fake.stop()


@pytest.fixture
def fake_ur(fake_ur_factory: FakeURFactory) -> FakeUR:
    """A fake UR5e controller on 127.0.0.2 with the default arguments."""
    return fake_ur_factory()
