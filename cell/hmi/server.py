"""The HMI as a running server: a zenoh session, the cell feed over it and uvicorn serving the app.

:class:`HmiServer` is what ``cell hmi`` runs in the foreground (:meth:`HmiServer.run`, until a
signal) and what a test runs on a thread (:meth:`HmiServer.start` / :meth:`HmiServer.stop`). Where
it may listen is decided here: a loopback address by default; any other address only with an
operator token, which every command must then carry.
"""

from __future__ import annotations

import ipaddress
import socket
import threading
import time
from pathlib import Path
from typing import Self

import uvicorn
import zenoh

from cell.hmi.app import CommandRate, create_app
from cell.hmi.feed import CellFeed
from hal.transport.config import open_session

DEFAULT_LISTEN = "127.0.0.1:8080"
MIN_TOKEN_CHARS = 16
START_TIMEOUT_S = 30.0
"""Hang guard: how long :meth:`HmiServer.start` waits for uvicorn to accept connections."""


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); ValueError names what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--listen {text!r}: expected HOST:PORT, e.g. {DEFAULT_LISTEN}")
    return host.strip("[]"), int(port)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name: it may resolve to anything


def read_token(path: str | Path) -> str:
    """The operator token in ``path`` (surrounding whitespace removed); ValueError when too short or missing."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"operator token file {str(path)!r} does not exist")
    token = path.read_text(encoding="utf-8").strip()
    if len(token) < MIN_TOKEN_CHARS or any(c.isspace() for c in token):
        raise ValueError(f"{path}: the operator token must be at least {MIN_TOKEN_CHARS} characters, no spaces "
                         "(e.g. python3 -c 'import secrets; print(secrets.token_urlsafe(24))')")
    return token


def _bound_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port``; OSError says why not (the port is taken, no such address)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(128)
    except OSError as exc:
        sock.close()
        raise OSError(f"the HMI cannot listen on {host}:{port}: {exc.strerror or exc}") from exc
    sock.set_inheritable(True)
    return sock


class HmiServer:
    """The HMI on ``host:port`` over a zenoh session opened from ``zenoh_config`` (see module docstring)."""

    def __init__(self, zenoh_config: zenoh.Config, host: str, port: int, *, default_cell: str = "cell0",
                 token: str | None = None, rate: CommandRate | None = None) -> None:
        if not is_loopback(host) and token is None:
            raise ValueError(f"the HMI listens on {host}, which is not loopback: give an operator token "
                             "(--token-file, or [hmi] token_file in the station file); no command is accepted "
                             "without it")
        self.host, self.port = host, port
        self._socket = _bound_socket(host, port)  # a taken port is refused here, before anything says "serving"
        try:
            self.session = open_session(zenoh_config)
        except BaseException:
            self._socket.close()
            raise
        self.feed = CellFeed(self.session).start()
        self.app = create_app(self.feed, default_cell=default_cell, token=token, rate=rate)
        self.server = uvicorn.Server(uvicorn.Config(self.app, host=host, port=port, log_level="warning",
                                                    access_log=False, lifespan="off"))
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def run(self) -> None:
        """Serve in the foreground until SIGINT or SIGTERM (uvicorn's handlers), then release everything."""
        try:
            self.server.run(sockets=[self._socket])
        finally:
            self._release()

    def start(self) -> Self:
        """Serve on a thread; returns once the server accepts connections (RuntimeError if it cannot)."""
        self._thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self._socket]},
                                        name="hmi-uvicorn", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                self._release()
                raise RuntimeError(f"the HMI could not serve on {self.host}:{self.port}")
            time.sleep(0.02)
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self.server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout)
        self._release()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _release(self) -> None:
        self._socket.close()
        self.feed.close()
        try:
            self.session.close()  # type: ignore[no-untyped-call]
        except zenoh.ZError:
            pass  # closed already
