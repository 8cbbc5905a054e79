"""Zenoh configuration: the loopback-only default and explicit station configs.

The zenoh default config multicasts on the LAN and listens on every interface. Nothing in this
project opens a session from it: :func:`loopback_config` builds a peer that talks only to the
``tcp/127.0.0.1:PORT`` endpoints it is given, with multicast and gossip scouting off. Production
set-ups (TLS, auth, routers, remote endpoints) are an explicit json5 file read by :func:`load_config`.
"""

from __future__ import annotations

import json
import os
import re
import socket
from collections.abc import Sequence
from typing import Literal

import zenoh

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
"""Where ``cell devices --sim`` listens and the cell connects unless told otherwise."""

DEFAULT_LEASE_MS = 3000
"""Link lease: a peer that stays silent this long is declared gone and its liveliness tokens vanish.

A process that dies closes its sockets and is noticed at once; the lease bounds the time to notice a
hung process. Keep-alives go out four times per lease.
"""

CONNECT_RETRY_MS = (100, 1000)
"""First and longest retry period for a connect endpoint that is not up yet (a device started later)."""

OPEN_DELAY_MS = 100
"""How long opening a session that connects waits for its links (zenoh's default: 500 ms).

On loopback a link is up within a few ms; a request made before it is up finds no device, so the
clients also wait briefly for a device's token before declaring it absent.
"""

_LOOPBACK_ENDPOINT = re.compile(r"^tcp/127\.0\.0\.1:(\d{1,5})$")


def check_loopback_endpoint(endpoint: str) -> int:
    """Return the port of a ``tcp/127.0.0.1:PORT`` endpoint; raise ValueError naming anything else."""
    m = _LOOPBACK_ENDPOINT.match(endpoint)
    if m is None:
        raise ValueError(f"endpoint {endpoint!r} is not a loopback endpoint of the form tcp/127.0.0.1:PORT; "
                         "other endpoints belong in an explicit station config (load_config)")
    port = int(m.group(1))
    if not 0 < port < 65536:
        raise ValueError(f"endpoint {endpoint!r}: port {port} is outside 1..65535")
    return port


ZenohMode = Literal["peer", "client", "router"]


def loopback_config(listen: Sequence[str] = (), connect: Sequence[str] = (), *,
                    lease_ms: int = DEFAULT_LEASE_MS, mode: ZenohMode = "peer") -> zenoh.Config:
    """A config that listens and connects only on the given 127.0.0.1 endpoints, scouting off.

    With neither ``listen`` nor ``connect`` the session reaches nothing outside its own process
    (in-process publishers, queryables and subscribers still meet). ``mode`` is a peer by default;
    a line of cells is a ``router`` (``cell router``) with every cell and HMI a ``client`` of it:
    zenoh routes between the clients of a router, while peers connected only to a router, with
    gossip off, do not reach each other through it.
    """
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"mode: expected peer, client or router, got {mode!r}")
    if isinstance(listen, str) or isinstance(connect, str):
        raise TypeError("listen and connect take a sequence of endpoints, not a single string")
    for endpoint in (*listen, *connect):
        check_loopback_endpoint(endpoint)
    if not isinstance(lease_ms, int) or lease_ms < 100:
        raise ValueError(f"lease_ms: expected an integer >= 100, got {lease_ms!r}")
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    config.insert_json5("scouting/delay", str(OPEN_DELAY_MS))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("connect/retry", json.dumps({"period_init_ms": CONNECT_RETRY_MS[0],
                                                     "period_max_ms": CONNECT_RETRY_MS[1],
                                                     "period_increase_factor": 2}))
    config.insert_json5("transport/link/tx/lease", str(lease_ms))
    config.insert_json5("transport/link/tx/keep_alive", "4")
    return config


def load_config(path: str | os.PathLike[str]) -> zenoh.Config:
    """Read an explicit station config (json5, zenoh's own format); errors name the file."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"zenoh config {path!r} does not exist")
    try:
        return zenoh.Config.from_file(path)
    except zenoh.ZError as exc:
        raise ValueError(f"zenoh config {path!r} is not valid: {exc}") from exc


def open_session(config: zenoh.Config) -> zenoh.Session:
    """Open a session; a failure (port in use, bad endpoint) raises ConnectionError with zenoh's reason."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        listen = config.get_json("listen/endpoints")
        raise ConnectionError(f"could not open a zenoh session (listen {listen}): {exc}") from exc


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for tests; another process may take it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_loopback_endpoint() -> str:
    """``tcp/127.0.0.1:PORT`` on a port from :func:`free_loopback_port`."""
    return f"tcp/127.0.0.1:{free_loopback_port()}"
