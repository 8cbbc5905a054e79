"""`cell command NAME`: send a PackML command (start, stop, hold, ...) to a running controller, or read its state."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import zenoh

from cell.commands.arguments import loopback_endpoint
from cell.runtime.control import (
    DEFAULT_CONTROL_ENDPOINT,
    CellControlError,
    read_state,
    send_command,
    send_order,
)
from cell.runtime.packml import Command
from hal.transport.config import load_config, loopback_config, open_session
from hal.transport.keys import KeySpace

STATUS = "status"
ORDER = "order"


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    names = [c.value for c in Command]
    p = subparsers.add_parser(
        "command", help="send a PackML command to the running controller, or print its state",
        description="Send one command on shoepack/<cell_id>/cell/command and print the controller's reply, "
                    f"or '{STATUS}' to print the current cell/state, or '{ORDER} --tree T' (in Idle) to choose "
                    "the packing tree of the next order (changeover). Exit status: 0 accepted, 1 refused, "
                    "2 bad arguments, 3 no controller answered.")
    p.add_argument("name", choices=[*names, STATUS, ORDER], metavar="NAME",
                   help=f"one of {', '.join(names)}, or {STATUS}, or {ORDER}")
    p.add_argument("--tree", default=None, help=f"with {ORDER}: a tree name (trees/data) or a tree file path "
                                                "on the controller's machine")
    p.add_argument("--connect", default=DEFAULT_CONTROL_ENDPOINT, type=loopback_endpoint,
                   help=f"the controller's loopback endpoint (default {DEFAULT_CONTROL_ENDPOINT})")
    p.add_argument("--router", default=None, type=loopback_endpoint, metavar="ENDPOINT",
                   help="a line's zenoh router (cell router) that the cell joined with cell run --router; "
                        "replaces --connect")
    p.add_argument("--zenoh-config", type=Path, default=None,
                   help="explicit zenoh config (json5) for a remote or secured station; replaces --connect")
    p.add_argument("--cell-id", default="cell0", help="cell id (default cell0)")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the reply (default 2)")
    p.add_argument("--json", action="store_true", help="print the reply as JSON")
    p.set_defaults(func=run)



def run(args: argparse.Namespace) -> int:
    if (args.name == ORDER) != (args.tree is not None):
        print(f"cell command: --tree goes with '{ORDER}' and '{ORDER}' needs --tree", file=sys.stderr)
        return 2
    try:
        keys = KeySpace(args.cell_id)
        if args.zenoh_config:
            config = load_config(args.zenoh_config)
        elif args.router:
            config = loopback_config(connect=[args.router], mode="client")
        else:
            config = loopback_config(connect=[args.connect])
    except (ValueError, FileNotFoundError) as exc:
        print(f"cell command: {exc}", file=sys.stderr)
        return 2
    try:
        session: zenoh.Session = open_session(config)
    except ConnectionError as exc:
        print(f"cell command: {exc}", file=sys.stderr)
        return 3
    try:
        if args.name == STATUS:
            reply = read_state(session, keys, timeout=args.timeout)
        elif args.name == ORDER:
            reply = send_order(session, keys, args.tree, timeout=args.timeout)
        else:
            reply = send_command(session, keys, args.name, timeout=args.timeout)
    except CellControlError as exc:
        print(f"cell command: {exc}", file=sys.stderr)
        return 3
    finally:
        session.close()  # type: ignore[no-untyped-call]
    if args.json:
        print(json.dumps(reply))
    elif args.name == STATUS:
        fault = reply.get("last_fault")
        print(f"{reply.get('state')}  step={reply.get('step')}  "
              f"last_fault={fault.get('reason') if isinstance(fault, dict) else None}  "
              f"valid now: {', '.join(reply.get('allowed_commands', []))}")
    elif reply.get("ok") and args.name == ORDER:
        print(f"{ORDER}: accepted: {reply.get('taken')}")
    elif reply.get("ok"):
        print(f"{args.name}: accepted, cell is now {reply.get('state')}")
    else:
        print(f"{args.name}: refused: {reply.get('error')}", file=sys.stderr)
    return 0 if reply.get("ok", True) else 1
