"""`cell run`: pack pairs of shoes with a packing tree, on the embedded simulated station or a remote one.

Default (DESIGN.md "Command line"): a simulated station (SimStation around a CellWorld) served on a
loopback zenoh peer in this process, the controller reaching it only through the zenoh clients.
``--config station.toml`` reaches another process (``cell devices --sim``) or a real station.
Without ``--shoe`` the embedded station simulates the catalogue index's ``default_shoe``
(domain/catalogue/catalogue.yaml); without ``--box`` it uses the shoe file's ``default_box`` and without
``--tree`` the shipped tree named as the shoe type. Per pair: reset the simulated world to ``--combo`` (or a seeded random combination the shoe type can
take), run the tree to its end, print progress per stage and step and a summary, or with ``--json``
one JSON object per pair. The pairs run under the PackML state machine (cell/runtime/controller.py):
``--control ENDPOINT`` serves ``cell/command`` and ``cell/state`` and waits for an operator's reset
and start; it never exits on an operator's command (``--exit-on-stop``: on a stop), only on a
signal (SIGTERM, SIGINT: the cell is stopped first) or after ``--wait-s`` without a command.
``--log PATH`` records every pair in the production log. Exit status 0 when every pair
was packed, 1 if any failed or the run ended early, 2 on bad input or when the station cannot be
reached.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import secrets
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from cell.faults import CATALOGUE
from cell.runtime.pairs import PAIR_TIMEOUT_S, STAGES, PairHooks, pack_pair, pick_combo, simulated_shoe
from cell.runtime.production_log import ProductionLogError
from cell.tools.observing import open_observers, print_written
from domain.catalogue import ShoeModel, default_shoe, load_shoe
from domain.scene import COMBINATIONS
from hal.interfaces import DeviceError
from hal.transport.keys import KeySpace
from trees.loader import TreeFileError, TreeSpec, load_tree

if TYPE_CHECKING:
    from cell.config import StationConfig
    from cell.runtime.contracts import Station
    from cell.runtime.observers import Observers
    from cell.station import DirectStation, ZenohStation

__all__ = ["PAIR_TIMEOUT_S", "STAGES", "PairHooks", "add_parser", "pack_pair", "pick_combo", "run"]

CONTROL_ON_STATION = "station"

DRAWN_SEEDS = 100_000
"""A run without --seed draws one below this (printed, so the run can be repeated)."""
"""``--control station``: serve PackML control on the station's own session rather than a loopback listener."""
DEFAULT_PERCEPTION = "keypointnet"
"""Perception when ``--perception`` is not given: the camera pipeline, as on a real station."""
PERCEPTION_NOTE = ("oracle = the simulator's ground-truth keypoints, for testing a tree apart from perception; "
                   "the default, keypointnet, reads the camera (depth detection + the shipped KeypointNet)")


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "run", help="pack pairs of shoes on the (simulated) station",
        description="Pack pairs with a packing tree. Default: the embedded simulated station, served on a "
                    "loopback zenoh peer in this process and reached through the zenoh clients. "
                    "--config station.toml: a station in another process (cell devices --sim) or a real one.")
    p.add_argument("--shoe", default=None, metavar="NAME|PATH",
                   help="shoe type: a catalogue name or a shoe file (default: the catalogue's default_shoe; "
                        "with --config: the station's)")
    p.add_argument("--box", default=None, metavar="NAME|PATH", help="box type (default: the shoe file's default_box)")
    p.add_argument("--tree", default=None, metavar="NAME|PATH",
                   help="tree name or file (default: the shipped tree named as the shoe type)")
    p.add_argument("--combo", default="random", choices=COMBINATIONS + ("random",),
                   help="initial combination (default random)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the world (pair i uses seed+i); without it a seed is drawn and printed, so any run "
                        "can be repeated")
    p.add_argument("--pairs", type=int, default=1, help="number of pairs (default 1)")
    p.add_argument("--no-contact", action="store_true", help="never place by contact: topple every top to side")
    p.add_argument("--json", action="store_true", help="one JSON summary per pair on stdout (progress on stderr)")
    p.add_argument("--perception", choices=("keypointnet", "oracle"), default=None,
                   help=f"perception (default {DEFAULT_PERCEPTION}, or the config's perception.mode; {PERCEPTION_NOTE})")
    p.add_argument("--weights", default=None, metavar="PATH",
                   help="KeypointNet weights for the embedded station (default perception/weights/keypointnet.pt)")
    p.add_argument("--noise-m", type=float, default=0.0, help="oracle keypoint noise sd (m, default 0)")
    p.add_argument("--time-scale", type=float, default=math.inf,
                   help="embedded station: sim seconds per real second (default inf; 1 = real time)")
    p.add_argument("--config", default=None, help="station.toml of a remote or real station (docs/station.md)")
    p.add_argument("--record", default=None, metavar="DIR|FILE.mcap",
                   help="FILE.mcap: record camera images, keypoints, arm joint states and transforms, tree status, "
                        "PackML and skill steps as MCAP for Foxglove and `cell replay` (docs/recording.md); "
                        "DIR: write camera frames with keypoints, tree snapshots and section pictures to DIR")
    p.add_argument("--foxglove", default=None, metavar="HOST:PORT",
                   help="serve the same topics live to Foxglove (WebSocket) on this loopback address, e.g. "
                        "127.0.0.1:8765 (port 0: a free one); other hosts are refused")
    p.add_argument("--control", default=None, metavar="ENDPOINT|station",
                   help="serve cell/command and cell/state (PackML) on this loopback endpoint, e.g. "
                        "tcp/127.0.0.1:7448, or 'station': on the --config station's own zenoh session "
                        "(a secured station: through its router, under its access control); then wait for "
                        "an operator's reset and start (cell command ...)")
    p.add_argument("--router", default=None, metavar="ENDPOINT",
                   help="a machine on a line: serve PackML control and the HMI's telemetry through the line's zenoh "
                        "router at this loopback endpoint (cell router), instead of listening with --control")
    p.add_argument("--cell-id", default=None, metavar="ID",
                   help="the cell's id on the line (keys shoepack/ID/cell/...; default cell0, or the --config "
                        "station's)")
    p.add_argument("--wait-s", type=float, default=None,
                   help="with --control: give up after this many seconds without a command in a wait state")
    p.add_argument("--exit-on-stop", action="store_true",
                   help="with --control: end the run once an operator's stop has brought the cell to Stopped "
                        "(default: wait there for reset, as an unattended station does)")
    p.add_argument("--log", default=None, metavar="PATH",
                   help="production log (SQLite) to record every pair in (default: $SHOEPACK_PRODUCTION_LOG or "
                        "$XDG_STATE_HOME/shoepack/production.sqlite3, what `cell log` reads)")
    p.add_argument("--no-log", action="store_true", help="record nothing in the production log")
    p.add_argument("--fault", action="append", default=[], metavar="NAME[@STEP]",
                   help="simulated station (embedded, --in-process, or a --config with station.simulated = true, "
                        "added to its [faults]): inject a fault in every pair, at the STEP-th skill (default the "
                        f"first it applies to); repeatable. Names: {', '.join(CATALOGUE)} (docs/operations.md)")
    p.add_argument("--in-process", action="store_true",
                   help="tests/benchmarks only: call the simulated devices directly instead of over zenoh")
    p.set_defaults(func=run)


def _fail(message: str) -> int:
    print(f"cell run: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    if args.pairs < 1:
        return _fail("--pairs must be at least 1")
    if not args.time_scale > 0:
        return _fail("--time-scale must be positive")
    if args.config is not None and args.in_process:
        return _fail("--in-process runs the embedded simulator; it cannot be combined with --config")
    if args.no_log and args.log is not None:
        return _fail("--no-log and --log contradict each other: give one")
    out = sys.stderr if args.json else sys.stdout
    if args.seed is None:
        args.seed = secrets.randbelow(DRAWN_SEEDS)
        print(f"cell run: seed {args.seed} (drawn; --seed {args.seed} repeats this run)", file=out, flush=True)
    overrides = {"use_contact": False} if args.no_contact else None
    spec: TreeSpec | None = None
    recorder = None
    try:
        from cell.faults import parse_faults

        faults = parse_faults(args.fault)
        _check_control(args)
        recorder = open_observers(args.record, args.foxglove, controlled=_controlled(args),
                                  out=sys.stderr if args.json else sys.stdout)
        model = None
        if args.config is None:  # the shoe and the tree are known before any device is started
            model = load_shoe(args.shoe or default_shoe())
            spec = load_tree(args.tree or model.name, overrides=overrides)
        station = _open_station(args, model)
    except (FileNotFoundError, TreeFileError, ValueError, ConnectionError, OSError) as exc:
        if recorder is not None:
            recorder.close()
        return _fail(str(exc))
    try:
        shoe = _station_shoe(station, args.shoe)
        if spec is None:
            spec = load_tree(args.tree or shoe, overrides=overrides)
    except (FileNotFoundError, TreeFileError, ValueError) as exc:
        _close(station, recorder)
        return _fail(str(exc))
    if recorder is not None:
        _attach_recorder(station, recorder)
    injector = None
    config = _station_config(station) if args.config is not None else None
    if config is not None and config.faults:  # the station config's [faults] first, then --fault
        faults = parse_faults(config.faults) + faults
    if faults:
        from cell.faults import FaultInjector

        seed = config.fault_seed if config is not None and config.fault_seed is not None else args.seed
        try:
            injector = FaultInjector(faults, seed=seed).attach(station)
        except ValueError as exc:
            _close(station, recorder)
            return _fail(str(exc))
    print(f"cell run: {station.description}", file=out, flush=True)
    if station.perception_mode == "oracle":
        print(f"  ({PERCEPTION_NOTE})", file=out, flush=True)
    remote = _station_config(station)
    timeouts = remote.timeouts if remote is not None else None
    try:
        summaries, end_reason = _run_pairs(args, station, spec, recorder, out,
                                           timeouts.pair_s if timeouts else PAIR_TIMEOUT_S, injector)
    except (RuntimeError, DeviceError, ConnectionError, ValueError, ProductionLogError) as exc:
        # the arm could not go home, the world could not reset, the control endpoint is taken, a bad log
        print(f"cell run: {exc}; stopping", file=sys.stderr)
        return 1
    finally:
        _close(station, recorder)
    _print_totals(summaries, out)
    if recorder is not None:
        print_written(recorder, len(summaries), out)
    if end_reason is not None:
        print(f"cell run: ended early: {end_reason}", file=sys.stderr)
    complete = len(summaries) == args.pairs if not _controlled(args) else len(summaries) >= 1
    return 0 if summaries and complete and all(s["success"] for s in summaries) else 1


def _run_pairs(args: argparse.Namespace, station: DirectStation | ZenohStation, spec: TreeSpec,
               recorder: Observers | None, out: Any,
               pair_timeout_s: float, faults: Any = None) -> tuple[list[dict[str, Any]], str | None]:
    """The pairs under the PackML runtime, with the control server and the production log if asked."""
    from cell.runtime.control import CellControlServer
    from cell.runtime.controller import CellRuntime
    from cell.runtime.packml import CellStateMachine
    from cell.runtime.production_log import ProductionLog, default_log_path
    from cell.station import ZenohStation
    from cell.tools.progress import PairProgress
    from cell.tools.telemetry import CellTelemetry
    from hal.transport.config import loopback_config, open_session

    progress = PairProgress.for_terminal(args.pairs, out, args.json)

    def emit(summary: dict[str, Any]) -> None:
        if args.json:
            print(json.dumps(summary), flush=True)
        progress.pair_ended(summary)

    machine = CellStateMachine()
    log = None if args.no_log else ProductionLog(args.log if args.log is not None else default_log_path())
    if log is not None:
        print(f"cell run: production log {log.path} (cell log; --no-log to record nothing)", file=out, flush=True)
    session = server = None
    telemetry: CellTelemetry | None = None
    try:
        if _controlled(args):
            remote = _station_config(station)
            keys = remote.keys if remote is not None else KeySpace(args.cell_id or KeySpace().cell_id)
            host = station.session if args.control == CONTROL_ON_STATION and isinstance(station, ZenohStation) else None
            if host is None:
                config = loopback_config(connect=[args.router], mode="client") if args.router is not None \
                    else loopback_config(listen=[args.control])
                session = host = open_session(config)
            server = CellControlServer(host, machine, keys, on_order=lambda tree: runtime.select_tree(tree))
            telemetry = CellTelemetry(host, keys, log)
            assert recorder is not None  # a controlled run always observes its pairs (run())
            recorder.members.append(telemetry)
        overrides = {"use_contact": False} if args.no_contact else None
        runtime = CellRuntime(station, spec, machine, log=log, auto=not _controlled(args), recorder=recorder,
                              quiet=False, out=out, pair_timeout_s=pair_timeout_s, on_summary=emit,
                              wait_timeout_s=args.wait_s, faults=faults, exit_on_stop=args.exit_on_stop,
                              tree_loader=lambda name: load_tree(name, overrides=overrides),
                              orders=None if _controlled(args) else 1)
        if server is not None:
            server.start()
            where = f"the line's router {args.router}" if args.router is not None else args.control
            print(f"cell run: PackML control on {where} ({keys.prefix}/cell/command, cell/order; the HMI's "
                  "cell/tree, cell/perception, cell/pair, cell/figures); "
                  "waiting for `cell command reset` and `cell command start`", file=out, flush=True)
        with _stop_on_signals(runtime):
            summaries = runtime.run(args.pairs, args.combo, args.seed)
        return summaries, runtime.end_reason
    finally:
        if server is not None:
            server.close()
        if telemetry is not None:  # before its session closes
            assert recorder is not None
            recorder.members.remove(telemetry)
            telemetry.close()
        if session is not None:
            session.close()  # type: ignore[no-untyped-call]
        if log is not None:
            log.close()


@contextlib.contextmanager
def _stop_on_signals(runtime: Any) -> Iterator[None]:
    """SIGTERM and SIGINT stop the cell as an operator's stop would (the arm halts, the pair is logged)
    and the run ends at rest; a second signal raises KeyboardInterrupt (the pair loop still stops the arm).

    Only the main thread may install handlers: elsewhere (a test running ``main`` on a thread) the
    process's own handlers stay.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        if len(received) > 1:
            raise KeyboardInterrupt
        name = signal.Signals(signum).name
        # request_exit takes the machine's lock, which the interrupted main thread may hold: another thread
        threading.Thread(target=runtime.request_exit, args=(f"stopped by {name}",), name="signal-stop",
                         daemon=True).start()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _open_station(args: argparse.Namespace, model: ShoeModel | None) -> DirectStation | ZenohStation:
    """The station: ``--config``'s, or the embedded one simulating ``model`` in its default box (or ``--box``)."""
    from cell.station import DirectStation, ZenohStation  # heavy imports only when a station is needed

    if args.config is not None:
        from cell.config import load_station_config

        config = load_station_config(args.config)
        return ZenohStation.connect(config, perception=args.perception, seed=args.seed)
    if model is None:
        raise ValueError("the embedded station needs a shoe model")
    shoe = args.shoe or model.name  # as given (a catalogue name or a file), so the station loads the same file
    box = args.box or model.default_box
    weights = None
    if args.weights is not None:
        weights = Path(args.weights)
        if not weights.is_file():
            raise FileNotFoundError(f"--weights {args.weights!r} does not exist")
    if args.in_process:
        return DirectStation.create(shoe, box, seed=args.seed, noise_m=args.noise_m, time_scale=args.time_scale,
                                    perception=args.perception or DEFAULT_PERCEPTION, weights=weights)
    return ZenohStation.embedded(shoe, box, seed=args.seed, perception=args.perception or DEFAULT_PERCEPTION,
                                 time_scale=args.time_scale, noise_m=args.noise_m, weights=weights,
                                 cell_id=args.cell_id or KeySpace().cell_id)


def _station_config(station: Station) -> StationConfig | None:
    """The config of a station reached over zenoh (keys, camera pose, faults, timeouts); None for one in process."""
    from cell.station import ZenohStation

    return station.config if isinstance(station, ZenohStation) else None


def _station_shoe(station: Station, wanted: str | None) -> str:
    """The shoe type the tree is for: the simulated station's (checked against ``--shoe``) or ``--shoe``
    (a shoe file's path stands for the type it names)."""
    if wanted is not None and (wanted.endswith((".yaml", ".yml")) or "/" in wanted):
        wanted = load_shoe(wanted).name
    actual = simulated_shoe(station)
    if actual is not None and wanted is not None and wanted != actual:
        raise ValueError(f"--shoe {wanted!r} but the station simulates {actual!r} shoes")
    shoe = wanted or actual
    if shoe is None:
        raise ValueError("--shoe is required for a real station (which tree to run)")
    return str(shoe)


def _controlled(args: argparse.Namespace) -> bool:
    """Whether an operator controls the run (PackML commands over zenoh) rather than the run itself."""
    return args.control is not None or args.router is not None


def _check_control(args: argparse.Namespace) -> None:
    """--control, --router and --cell-id as given make sense together; ValueError names what does not."""
    from hal.transport.config import check_loopback_endpoint

    if args.control is not None and args.router is not None:
        raise ValueError("--control listens for operators, --router joins a line's router: give one")
    if args.control == CONTROL_ON_STATION:
        if args.config is None:
            raise ValueError("--control station serves on the session of a --config station; give --config")
    elif args.control is not None:
        check_loopback_endpoint(args.control)
    if args.router is not None:
        check_loopback_endpoint(args.router)
    if args.cell_id is not None:
        if args.config is not None:
            raise ValueError("--cell-id names the embedded station's cell; a --config station's is its "
                             "[station] cell_id")
        KeySpace(args.cell_id)  # one key chunk, or ValueError with why not


def _close(station: Station, recorder: Observers | None) -> None:
    """The station's devices and sessions, then the recorders (which flush their files)."""
    station.close()
    if recorder is not None:
        recorder.close()


def _attach_recorder(station: DirectStation | ZenohStation, recorder: Observers) -> None:
    """The observers see every perception with its frame, and the Foxglove ones follow the arm."""
    from cell.tools.observing import attach_observers
    from domain.scene import default_camera_pose

    remote = _station_config(station)
    pose = remote.camera_pose if remote is not None else default_camera_pose()
    weights = remote.weights if remote is not None else None
    attach_observers(station, recorder, pose, {"station": station.description, "perception": station.perception_mode,
                                               "weights": None if weights is None else str(weights)})


def _print_totals(summaries: list[dict[str, Any]], out: Any) -> None:
    if not summaries:
        return
    packed = sum(s["success"] for s in summaries)
    robot = sum(s["robot_time_s"] for s in summaries) / len(summaries)
    print(f"summary: {packed}/{len(summaries)} pairs packed, mean robot time {robot:.1f} s per pair, "
          f"{sum(s['toppling_count'] for s in summaries)} topples, {sum(s['retries'] for s in summaries)} retries",
          file=out, flush=True)


def main(argv: list[str] | None = None) -> int:
    """`python -m cell.commands.run ...`: the same command without the rest of the CLI."""
    parser = argparse.ArgumentParser(prog="cell")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["run", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
