"""The `cell` command line (also `python -m cell`).

Subcommands live in cell/commands/, one module each, listed here by name so a reader can find
them; a module is imported only when the parser is built.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

COMMAND_MODULES: tuple[str, ...] = (
    "cell.commands.run",
    "cell.commands.devices",
    "cell.commands.bench",
    "cell.commands.perception",
    "cell.commands.tree",
    "cell.commands.sim",
    "cell.commands.log",
    "cell.commands.control",
    "cell.commands.calibrate",
    "cell.commands.doctor",
    "cell.commands.replay",
    "cell.commands.router",
    "cell.commands.hmi",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cell", description="Controller of the robotic shoe-packing cell (simulated station by default).")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
