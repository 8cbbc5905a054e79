"""`cell router --listen tcp/127.0.0.1:7447`: a line's zenoh router, which the cells and the HMI join as clients.

A packing line is several cells: each runs ``cell run --router ENDPOINT --cell-id ID``, and one HMI
(``cell hmi --router ENDPOINT``) sees them all (``shoepack/*/cell/state``). This is zenoh's own router
(zenoh-python in router mode), on loopback with scouting off like every default session here; a
line spread over machines gets an explicit zenoh config with TLS and access control instead
(docs/operations.md, "Security"). Runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from types import FrameType

from cell.commands.arguments import loopback_endpoint
from hal.transport.config import loopback_config, open_session

DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7446"


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "router", help="run a line's zenoh router (cells and the HMI join it with --router)",
        description="Route between the cells of a line and their HMI: zenoh's router on a loopback endpoint, "
                    "scouting off. Runs until SIGINT or SIGTERM.")
    p.add_argument("--listen", default=DEFAULT_ROUTER_ENDPOINT, type=loopback_endpoint,
                   help=f"loopback endpoint to route on (default {DEFAULT_ROUTER_ENDPOINT})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        session = open_session(loopback_config(listen=[args.listen], mode="router"))
    except ConnectionError as exc:  # the port is taken
        print(f"cell router: cannot route on {args.listen}: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        print(f"cell router: routing on {args.listen} (cells: cell run --router {args.listen} --cell-id ID; "
              f"HMI: cell hmi --router {args.listen})", flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        session.close()  # type: ignore[no-untyped-call]
    print("cell router: stopped", flush=True)
    return 0
