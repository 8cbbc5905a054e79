"""`cell hmi --listen 127.0.0.1:8080 --connect ENDPOINT|station.toml`: the operator's web page for a cell or a line.

``--connect`` is what the controller serves: the loopback endpoint of ``cell run --control``, or a
station file (its zenoh session, for ``cell run --config station.toml --control station``: a secured
station, through its router). ``--router`` joins a line's router (``cell router``) and shows every
cell on it (``/line``). The page is served on ``--listen``, loopback by default; another address needs
an operator token (``--token-file`` or the station file's ``[hmi] token_file``). Docs: docs/hmi.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import zenoh

from cell.commands.arguments import loopback_endpoint
from cell.runtime.control import DEFAULT_CONTROL_ENDPOINT
from hal.transport.config import check_loopback_endpoint, loopback_config
from hal.transport.keys import KeySpace


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from cell.hmi.server import DEFAULT_LISTEN

    p = subparsers.add_parser(
        "hmi", help="serve the operator's web page (PackML buttons, camera, tree, figures) for a cell or a line",
        description="Serve the HMI: a page per cell (/cell/ID), a line view (/line) and a JSON API "
                    "(/api/state, POST /api/command, /api/docs). It is a zenoh client of the controller.")
    p.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help=f"where the page is served (default {DEFAULT_LISTEN}; a non-loopback host needs --token-file)")
    p.add_argument("--connect", default=DEFAULT_CONTROL_ENDPOINT, metavar="ENDPOINT|STATION.toml",
                   help=f"the controller's loopback endpoint (cell run --control; default {DEFAULT_CONTROL_ENDPOINT}) "
                        "or a station file (its zenoh session)")
    p.add_argument("--router", default=None, type=loopback_endpoint, metavar="ENDPOINT",
                   help="a line's zenoh router (cell router): show every cell that joined it")
    p.add_argument("--cell-id", default=None, help="the cell the page opens on (default cell0, or the station's)")
    p.add_argument("--token-file", type=Path, default=None,
                   help="a file holding the operator token; every command must then carry it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cell.hmi.server import HmiServer, parse_listen, read_token

    try:
        host, port = parse_listen(args.listen)
        config, cell_id, token_file = _session(args)
        token = read_token(token_file) if token_file is not None else None
        KeySpace(cell_id)
        server = HmiServer(config, host, port, default_cell=cell_id, token=token)
    except (ValueError, OSError) as exc:  # FileNotFoundError, ConnectionError, a port taken
        print(f"cell hmi: {exc}", file=sys.stderr)
        return 2
    print(f"cell hmi: serving {server.url}/ (cell {cell_id}; line view {server.url}/line; API {server.url}/api/docs)"
          + ("; commands need the operator token" if token else ""), flush=True)
    server.run()
    return 0


def _session(args: argparse.Namespace) -> tuple[zenoh.Config, str, Path | None]:
    """The zenoh config to open, the default cell and the token file, from --connect/--router/--token-file."""
    token_file: Path | None = args.token_file
    if args.router is not None:
        return loopback_config(connect=[args.router], mode="client"), args.cell_id or "cell0", token_file
    if args.connect.endswith(".toml"):
        from cell.config import load_station_config

        station = load_station_config(args.connect)
        return station.zenoh(), args.cell_id or station.cell_id, token_file or station.hmi_token_file
    check_loopback_endpoint(args.connect)
    return loopback_config(connect=[args.connect]), args.cell_id or "cell0", token_file
