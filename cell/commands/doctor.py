"""`cell doctor --config station.toml`: check each real device of a station and say what to do about a failure.

Run it where the drivers run (the machine on the robot's network with the camera on its USB). It
reads, never moves: the table lists every check, a next step under each failure, and the exit code
is 1 if any check failed (2 for a config that does not load).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cell.config import StationConfigError, load_station_config
from cell.tools.doctor import examine, table


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "doctor", help="check a real station's devices (reachable, identity, modes, frames, extrinsics)",
        description="Check the UR5e, its gripper's outputs and the D415 of a station config with "
                    "station.simulated = false; prints a table with a next step for each failure. Moves nothing.")
    p.add_argument("--config", type=Path, required=True, metavar="STATION_TOML", help="the station config")
    p.add_argument("--frames", type=int, default=5, help="camera frames to read (default 5)")
    p.add_argument("--json", action="store_true", help="one JSON object per check on stdout instead of the table")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        config = load_station_config(args.config)
    except (FileNotFoundError, StationConfigError) as exc:
        print(f"cell doctor: {exc}", file=sys.stderr)
        return 2
    findings = []
    for finding in examine(config, frames=args.frames):
        findings.append(finding)
        if args.json:
            print(json.dumps(finding.__dict__), flush=True)
    failed = sum(f.failed for f in findings)
    if not args.json:
        print(table(findings))
        print(f"\n{failed} check(s) failed" if failed else "\nall checks passed")
    return 1 if failed else 0
