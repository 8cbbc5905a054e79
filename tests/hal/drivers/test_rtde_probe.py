"""The protocol probe run before any ur_rtde object is built: every kind of port answers within its timeout.

Each case is a real socket on the loopback: nothing listening, a port that accepts and never answers
(what freezes a ur_rtde constructor), a server that speaks the RTDE handshake or the dashboard's
banner, and servers that answer something else.
"""

from __future__ import annotations

import socket
import struct
import threading
from collections.abc import Callable, Iterator

import pytest

from hal.drivers.rtde_probe import probe_dashboard, probe_rtde

Serve = Callable[[socket.socket], None]


@pytest.fixture
def server() -> Iterator[Callable[[Serve], int]]:
    """``server(handler) -> port``: a one-connection-at-a-time TCP server on 127.0.0.1, closed at teardown."""
    sockets: list[socket.socket] = []
    threads: list[threading.Thread] = []
    done = threading.Event()

    def start(handle: Serve) -> int:
        listener = socket.create_server(("127.0.0.1", 0))
        listener.settimeout(0.1)
        sockets.append(listener)

        def loop() -> None:
            while not done.is_set():
                try:
                    conn, _ = listener.accept()
                except TimeoutError:
                    continue
                except OSError:
                    return
                sockets.append(conn)
                handle(conn)

        thread = threading.Thread(target=loop, daemon=True)
        thread.start()
        threads.append(thread)
        return int(listener.getsockname()[1])

    yield start
    done.set()
    for s in sockets:
        s.close()
    for t in threads:
        t.join(2.0)


def _free_port() -> int:
    with socket.create_server(("127.0.0.1", 0)) as s:
        return int(s.getsockname()[1])


def _rtde_answer(accepted: int, kind: int = 86) -> Serve:
    def handle(conn: socket.socket) -> None:
        conn.settimeout(2.0)
        request = conn.recv(5)
        assert struct.unpack(">HBH", request) == (5, 86, 2)  # what a UR controller is asked first
        conn.sendall(struct.pack(">HBB", 4, kind, accepted))
    return handle


def test_rtde_handshake_accepted(server: Callable[[Serve], int]) -> None:
    result = probe_rtde("127.0.0.1", 2.0, port=server(_rtde_answer(1)))
    assert result.ok, result.detail
    assert "version 2 accepted" in result.detail


def test_rtde_version_refused_names_the_controller_software(server: Callable[[Serve], int]) -> None:
    result = probe_rtde("127.0.0.1", 2.0, port=server(_rtde_answer(0)))
    assert not result.ok and "too old" in result.detail


def test_another_protocol_is_not_taken_for_a_robot(server: Callable[[Serve], int]) -> None:
    result = probe_rtde("127.0.0.1", 2.0, port=server(_rtde_answer(1, kind=77)))
    assert not result.ok and "not a UR controller" in result.detail


def test_nothing_listening_is_said_so() -> None:
    result = probe_rtde("127.0.0.1", 2.0, port=_free_port())
    assert not result.ok and "nothing listens" in result.detail


@pytest.mark.parametrize("probe", [probe_rtde, probe_dashboard])
def test_a_port_that_accepts_and_never_answers_times_out(server: Callable[[Serve], int],
                                                         probe: Callable[..., object]) -> None:
    port = server(lambda conn: None)  # accept, keep the socket open, say nothing
    result = probe("127.0.0.1", 0.5, port=port)  # returns (a hang here is what the probe exists to prevent)
    assert not result.ok and "did not answer within 0.5 s" in result.detail  # type: ignore[attr-defined]


def test_dashboard_banner(server: Callable[[Serve], int]) -> None:
    port = server(lambda conn: conn.sendall(b"Connected: Universal Robots Dashboard Server\n"))
    result = probe_dashboard("127.0.0.1", 2.0, port=port)
    assert result.ok and result.detail.startswith("Connected: Universal Robots")


def test_a_stranger_greeting_on_the_dashboard_port_fails(server: Callable[[Serve], int]) -> None:
    port = server(lambda conn: conn.sendall(b"SSH-2.0-OpenSSH_9.2\r\n"))
    result = probe_dashboard("127.0.0.1", 2.0, port=port)
    assert not result.ok and "SSH-2.0" in result.detail
