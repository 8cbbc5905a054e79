"""`cell replay run.mcap`: run perception and the tree's decisions again on a recording and say where they differ.

The check before deploying new KeypointNet weights: record real pairs with ``cell run --record
FILE.mcap``, then ``cell replay FILE.mcap --weights NEW.pt`` perceives every recorded frame with the
new weights and lists, perception by perception, where the shoes detected, their states and sides,
the next step of the packing planner or the keypoints (beyond ``--tolerance-mm``) differ from the
recording (cell/tools/replay.py). Exit status 0 when it agrees everywhere, 1 when it differs, 2 on
bad input (no such file, not an MCAP, a recording without the topics a replay needs, unreadable weights).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cell.tools.replay import DEFAULT_TOLERANCE_MM, FrameComparison, RecordingError


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "replay", help="perceive a recording's frames again (new weights) and list where the result differs",
        description="Run KeypointNet and the packing planner's decisions on the frames of a `cell run --record "
                    "FILE.mcap` recording and report, perception by perception, where they now differ from "
                    "the recording. Exit 0: agrees everywhere; 1: differs; 2: bad input.")
    p.add_argument("recording", metavar="RUN.mcap", help="an MCAP recording of `cell run --record RUN.mcap`")
    p.add_argument("--weights", default=None, metavar="PATH",
                   help="KeypointNet weights to perceive with (default perception/weights/keypointnet.pt)")
    p.add_argument("--tolerance-mm", type=float, default=DEFAULT_TOLERANCE_MM, metavar="MM",
                   help=f"keypoints that moved further than this count as a difference (default "
                        f"{DEFAULT_TOLERANCE_MM:g} mm)")
    p.add_argument("--json", action="store_true", help="print one JSON report on stdout instead of the lines")
    p.set_defaults(func=run)


def _fail(message: str) -> int:
    print(f"cell replay: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from cell.tools.replay import KeypointReplay, read_recording, replay

    if not args.tolerance_mm >= 0:
        return _fail(f"--tolerance-mm must be 0 or more, got {args.tolerance_mm}")
    if args.weights is not None and not Path(args.weights).is_file():
        return _fail(f"--weights {args.weights}: no such file")
    try:
        recording = read_recording(args.recording)
    except RecordingError as exc:
        return _fail(str(exc))
    try:
        perceive = KeypointReplay(args.weights)
    except (FileNotFoundError, ValueError) as exc:
        return _fail(f"--weights: {exc}")
    weights = args.weights or "the shipped KeypointNet weights"
    out = sys.stderr if args.json else sys.stdout
    mode = (recording.info or {}).get("perception")
    print(f"cell replay: {recording.path}: {len(recording.frames)} perception(s) in {recording.pairs} pair(s)"
          + (f", recorded with perception {mode}" if mode else "") + f"; perceiving again with {weights}",
          file=out, flush=True)
    if mode == "oracle":
        print("  (the recording holds the simulator's ground truth: differences measure KeypointNet against it)",
              file=out, flush=True)
    results: list[FrameComparison] = []
    for result in replay(recording, perceive, args.tolerance_mm):
        results.append(result)
        if not args.json:
            print(_line(result), flush=True)
    differing = [r for r in results if not r.agrees]
    if args.json:
        report: dict[str, Any] = {"schema": "shoepack.replay_report/1", "recording": str(recording.path),
                                  "weights": args.weights, "tolerance_mm": args.tolerance_mm,
                                  "perceptions": len(results), "differing": len(differing),
                                  "agrees": not differing, "frames": [r.to_json() for r in results]}
        print(json.dumps(report), flush=True)
    if differing:
        where = ", ".join(f"pair {r.pair} frame {r.frame}" for r in differing)
        print(f"cell replay: differs from the recording on {len(differing)} of {len(results)} perception(s): {where}",
              file=out, flush=True)
        return 1
    print(f"cell replay: agrees with the recording on all {len(results)} perception(s)", file=out, flush=True)
    return 0


def _line(result: FrameComparison) -> str:
    then = f" (then {result.next_step})" if result.next_step else ""
    head = f"  pair {result.pair} frame {result.frame}{then}: "
    if result.agrees:
        shoes = ", ".join(result.replayed["table"] + [f"{s} in the box" for s in result.replayed["box"]]) or "no shoe"
        within = "" if result.keypoint_max_mm is None else f", keypoints within {result.keypoint_max_mm:.1f} mm"
        step = result.replayed["next_step"] or f"none ({result.replayed['why']})"
        return f"{head}agrees: {shoes}; next {step}{within}"
    return head + "DIFFERS:\n" + "\n".join(f"    - {d}" for d in result.differences)
