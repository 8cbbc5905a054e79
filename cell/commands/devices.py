"""`cell devices --sim | --config station.toml`: the station's arm, gripper and camera as their own process, on zenoh.

With ``--config`` the real UR5e, gripper and D415 of a station file (``station.simulated = false``) are
connected through hal/drivers/station.py and served on the file's zenoh session; the rest of this
docstring is about ``--sim``.

By default (``--world cell``) the devices act on a :class:`hal.sim.world.CellWorld` with ``--shoe``
(default: the catalogue index's ``default_shoe``), ``--box`` (default: the shoe file's ``default_box``)
and ``--seed``, and the process also serves the sim control keys ``sim/reset`` and
``sim/world`` (:mod:`hal.sim.control`) so a controller (``cell run --config``) can reset the pair and
read the ground truth. ``--world empty`` serves an empty table (transport benchmarks: no rendering
cost), built by :data:`HOOKS_FACTORY`.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import zenoh

from cell.commands.arguments import loopback_endpoint
from cell.config import StationConfig, load_station_config
from domain.catalogue import default_shoe, load_shoe
from hal.drivers.station import DEVICE_NAMES, RealStation
from hal.interfaces import DeviceError
from hal.sim.control import SimulatedCell, possible_combos
from hal.sim.devices import DEFAULT_WATCHDOG_S
from hal.sim.faults import DeviceServing, FaultActuator, FaultServer
from hal.sim.hooks import EmptyWorld, WorldHooks
from hal.sim.station import SimStation
from hal.transport.config import (
    DEFAULT_ENDPOINT,
    DEFAULT_LEASE_MS,
    load_config,
    loopback_config,
    open_session,
)
from hal.transport.keys import KeySpace

HooksFactory = Callable[[], WorldHooks]

HOOKS_FACTORY: HooksFactory = EmptyWorld
"""Builds the world of ``--world empty`` (one call per process)."""

READY_LINE = "devices ready"
"""The first words of the one line printed on stdout once the devices serve (tests wait for it)."""


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "devices", help="run the station's devices as their own process (simulated with --sim)",
        description="Serve the arm, gripper and camera on the zenoh keys of a cell until SIGINT/SIGTERM. "
                    "Prints one line starting with 'devices ready' when serving.")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--sim", action="store_true", help="simulated devices acting on a simulated world")
    which.add_argument("--config", type=Path, default=None, metavar="STATION_TOML",
                       help="the real devices of a station config with station.simulated = false: the UR5e "
                            "([arm]), its gripper ([gripper]) and the D415 ([realsense]) (docs/station.md)")
    sim = p.add_argument_group("simulated devices (--sim; with --config the station file says these)")
    p.add_argument("--devices", default=",".join(DEVICE_NAMES), type=_device_list, metavar="LIST",
                   help="with --config: which real devices to serve, comma separated (default all: "
                        f"{','.join(DEVICE_NAMES)}); bring-up serves one at a time")
    sim.add_argument("--endpoint", default=DEFAULT_ENDPOINT, type=loopback_endpoint,
                   help=f"loopback endpoint to listen on (default {DEFAULT_ENDPOINT})")
    sim.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                   help="explicit zenoh session config (json5) instead of --endpoint: a client of a secured "
                        "station's router (TLS, user/password, access control; docs/operations.md)")
    sim.add_argument("--cell-id", default="cell0", help="cell id, the second chunk of every key (default cell0)")
    sim.add_argument("--time-scale", default=math.inf, type=_time_scale,
                   help="sim seconds per real second: 'inf' = as fast as possible (default), 1 = real time")
    sim.add_argument("--lease-ms", default=DEFAULT_LEASE_MS, type=int,
                   help=f"zenoh link lease in ms: how fast a hung process is noticed (default {DEFAULT_LEASE_MS})")
    sim.add_argument("--state-rate", default=500.0, type=float, help="arm/state rate in Hz (default 500)")
    sim.add_argument("--watchdog-s", default=DEFAULT_WATCHDOG_S, type=_watchdog, metavar="S",
                   help=f"the arm makes a protective stop (outcome watchdog) when no controller heartbeat "
                        f"(arm/heartbeat) came for S real seconds during a motion; 0 or off disables it "
                        f"(default {DEFAULT_WATCHDOG_S})")
    sim.add_argument("--world", choices=("cell", "empty"), default="cell",
                   help="cell: shoes and box, with sim/reset and sim/world (default); empty: an empty table")
    sim.add_argument("--shoe", default=None, metavar="NAME|PATH",
                   help="shoe type: a catalogue name or a shoe file (default: the catalogue's default_shoe)")
    sim.add_argument("--box", default=None, metavar="NAME|PATH", help="box type (default: the shoe file's default_box)")
    sim.add_argument("--seed", default=0, type=int, help="seed of the world (default 0)")
    sim.add_argument("--combo", default=None, help="initial combination (default: none until sim/reset)")
    p.set_defaults(func=run)



def _device_list(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in DEVICE_NAMES]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"--devices: expected some of {', '.join(DEVICE_NAMES)}, got {text!r}")
    return names


def _time_scale(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"time scale {text!r} is not a number (use e.g. 1, 10 or inf)") from None
    if math.isnan(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"time scale must be positive, got {text!r}")
    return value


def _watchdog(text: str) -> float | None:
    if text.strip().lower() in ("0", "off", "none"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"watchdog {text!r} is not a number of seconds (or off)") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"watchdog must be a positive number of seconds or off, got {text!r}")
    return value or None


def _listening_session(zenoh_config: Path | None, endpoint: str, lease_ms: int) -> zenoh.Session | None:
    """The devices' session: the explicit json5 config, else a loopback listener; None (said why) if it fails."""
    try:
        return open_session(load_config(zenoh_config) if zenoh_config is not None
                            else loopback_config(listen=[endpoint], lease_ms=lease_ms))
    except (ConnectionError, FileNotFoundError, ValueError) as exc:
        print(f"cell devices: {exc}", file=sys.stderr)
        return None


def _real_station(args: argparse.Namespace) -> tuple[RealStation, StationConfig]:
    """The station config's real devices, connected; raises ValueError, FileNotFoundError or DeviceError."""
    config = load_station_config(args.config)
    if config.simulated:
        raise ValueError(f"{args.config}: station.simulated is true: serve a simulated station with "
                         "`cell devices --sim`, real devices need station.simulated = false")
    station = RealStation(arm=config.arm, gripper=config.gripper, camera=config.realsense, devices=args.devices,
                          state_rate_hz=config.state_rate_hz)
    return station.connect(), config


def _host(args: argparse.Namespace, hooks_factory: HooksFactory | None) -> SimulatedCell | SimStation:
    """The simulated side: a cell world with sim control, or the devices on ``hooks_factory``'s world."""
    if hooks_factory is None and args.world == "cell":
        shoe = args.shoe or default_shoe()
        cell = SimulatedCell(shoe, args.box or load_shoe(shoe).default_box, seed=args.seed,
                             time_scale=args.time_scale, state_rate_hz=args.state_rate)
        cell.station.arm.watchdog_s = args.watchdog_s
        if args.combo is not None:
            if args.combo not in possible_combos(cell.world):
                cell.close()
                raise ValueError(f"--combo {args.combo!r} is not possible for {shoe!r} "
                                 f"(possible: {', '.join(possible_combos(cell.world))})")
            cell.world.reset(args.combo, seed=args.seed)
        return cell
    station = SimStation((hooks_factory or HOOKS_FACTORY)(), time_scale=args.time_scale,
                         state_rate_hz=args.state_rate)
    station.arm.watchdog_s = args.watchdog_s
    return station


def run(args: argparse.Namespace, hooks_factory: HooksFactory | None = None) -> int:
    """Serve until SIGINT or SIGTERM; returns the exit code."""
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _serve_real(args, stop) if args.config is not None else _serve_sim(args, hooks_factory, stop)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _serve_sim(args: argparse.Namespace, hooks_factory: HooksFactory | None, stop: threading.Event) -> int:
    try:
        keys = KeySpace(args.cell_id)
        host = _host(args, hooks_factory)
    except (FileNotFoundError, ValueError) as exc:
        print(f"cell devices: {exc}", file=sys.stderr)
        return 2
    session = _listening_session(args.zenoh_config, args.endpoint, args.lease_ms)
    if session is None:
        host.close()
        return 1
    try:
        servers: Any = host.serve(session, keys)
        fault_server = None
        if isinstance(host, SimulatedCell):  # faults a controller fires over sim/fault (hal/sim/faults.py)
            servers = DeviceServing(session, keys, host.station, servers)
            actuator = FaultActuator(host.world, host.station, servers, seed=args.seed).attach()
            fault_server = FaultServer(session, actuator, keys).start()
        try:
            what = "arm, gripper, camera" + (", sim" if isinstance(host, SimulatedCell) else "")
            watchdog = "off" if args.watchdog_s is None else f"{args.watchdog_s} s"
            where = args.endpoint if args.zenoh_config is None else f"zenoh config {args.zenoh_config}"
            print(f"{READY_LINE}: {what} of {keys.prefix} on {where} "
                  f"(time scale {args.time_scale}, arm watchdog {watchdog})", flush=True)
            while not stop.wait(0.5):
                pass
        finally:
            if fault_server is not None:
                fault_server.close()
            servers.close()
    finally:
        host.close()
        session.close()  # type: ignore[no-untyped-call]
    print("devices stopped", flush=True)
    return 0


def _serve_real(args: argparse.Namespace, stop: threading.Event) -> int:
    """The station config's real devices on its zenoh session: a listener on its loopback endpoint, or its json5."""
    try:
        station, config = _real_station(args)
    except (FileNotFoundError, ValueError) as exc:
        print(f"cell devices: {exc}", file=sys.stderr)
        return 2
    except DeviceError as exc:
        print(f"cell devices: {exc}\n(`cell doctor --config {args.config}` checks each device and says what to do)",
              file=sys.stderr)
        return 1
    session = _listening_session(config.zenoh_config, config.connect[0], config.lease_ms)
    if session is None:
        station.close()
        return 1
    try:
        with station.serve(session, config.keys):
            where = config.connect[0] if config.zenoh_config is None else f"zenoh config {config.zenoh_config}"
            robot = "" if station.link is None or station.link.identity is None else (
                f", robot {config.arm.host if config.arm else '?'} serial {station.link.identity.serial}")
            print(f"{READY_LINE}: {', '.join(station.served)} of {config.keys.prefix} on {where} "
                  f"(real devices{robot})", flush=True)
            while not stop.wait(0.5):
                pass
    finally:
        station.close()
        session.close()  # type: ignore[no-untyped-call]
    print("devices stopped", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """`python -m cell.commands.devices ...`: the same command without the rest of the CLI."""
    parser = argparse.ArgumentParser(prog="cell")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["devices", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
