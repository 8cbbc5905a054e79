"""Ask a UR controller whether it speaks RTDE before any ur_rtde object is built.

Every ur_rtde constructor raises ``RuntimeError`` at once when nothing listens, but blocks forever,
holding the GIL, when the port accepts and never answers (a wrong address that happens to be a
firewall, a hung controller): every thread of the process freezes with it. So the driver first asks
the two questions of the protocol itself on plain sockets with a timeout, the RTDE protocol version
(port 30004) and the dashboard server's banner (port 29999), and builds the ur_rtde interfaces only
when both answered, in a child process (hal/drivers/ur_link.py) all the same.
"""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
RTDE_PROTOCOL_VERSION = 2
_REQUEST_PROTOCOL_VERSION = 86  # 'V'
_DASHBOARD_BANNER = "Connected: Universal Robots Dashboard Server"


@dataclass(frozen=True)
class ProbeResult:
    """One port's answer: ``ok`` and, for a person, what was found or why it failed."""

    port: int
    ok: bool
    detail: str


def probe_rtde(host: str, timeout_s: float = 2.0, port: int = RTDE_PORT) -> ProbeResult:
    """Request RTDE protocol version 2 and read the controller's yes or no."""
    request = struct.pack(">HBH", 5, _REQUEST_PROTOCOL_VERSION, RTDE_PROTOCOL_VERSION)

    def ask(sock: socket.socket, deadline: float) -> str:
        sock.sendall(request)
        header = _read_exactly(sock, 3, deadline)
        size, kind = struct.unpack(">HB", header)
        body = _read_exactly(sock, size - 3, deadline) if size > 3 else b""
        if kind != _REQUEST_PROTOCOL_VERSION or len(body) != 1:
            raise _Unexpected(f"answered the RTDE version request with package type {kind} ({size} bytes): "
                              "not a UR controller's RTDE server")
        if body[0] != 1:
            raise _Unexpected(f"refused RTDE protocol version {RTDE_PROTOCOL_VERSION}: controller software too old "
                              "(PolyScope 3.4 / 5.0 or newer is needed)")
        return f"RTDE protocol version {RTDE_PROTOCOL_VERSION} accepted"

    return _probe(host, port, "RTDE", timeout_s, ask)


def probe_dashboard(host: str, timeout_s: float = 2.0, port: int = DASHBOARD_PORT) -> ProbeResult:
    """Read the dashboard server's banner line."""

    def ask(sock: socket.socket, deadline: float) -> str:
        line = _read_line(sock, deadline)
        if not line.startswith(_DASHBOARD_BANNER):
            raise _Unexpected(f"greeted with {line[:80]!r}, not the UR dashboard server's banner")
        return line

    return _probe(host, port, "dashboard", timeout_s, ask)


class _Unexpected(Exception):
    """The port answered, but not as a UR controller does."""


def _probe(host: str, port: int, what: str, timeout_s: float,
           ask: Callable[[socket.socket, float], str]) -> ProbeResult:
    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            return ProbeResult(port, True, ask(sock, deadline))
    except ConnectionRefusedError:
        return ProbeResult(port, False, f"nothing listens on {host}:{port} ({what}): is the robot powered and "
                                        "is this its address?")
    except TimeoutError:
        return ProbeResult(port, False, f"{host}:{port} ({what}) did not answer within {timeout_s:g} s: the port "
                                        "accepts (or the address is unreachable) but no UR controller speaks there")
    except _Unexpected as exc:
        return ProbeResult(port, False, f"{host}:{port} ({what}) {exc}")
    except OSError as exc:
        return ProbeResult(port, False, f"{host}:{port} ({what}): {exc.strerror or exc}")


def _read_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        sock.settimeout(max(1e-3, deadline - time.monotonic()))
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise _Unexpected("closed the connection without answering")
        data += chunk
    return data


def _read_line(sock: socket.socket, deadline: float, limit: int = 512) -> str:
    data = b""
    while not data.endswith(b"\n") and len(data) < limit:
        sock.settimeout(max(1e-3, deadline - time.monotonic()))
        chunk = sock.recv(1)
        if not chunk:
            raise _Unexpected("closed the connection without a banner")
        data += chunk
    return data.decode("utf-8", "replace").strip()
