"""Run the paper's reorientation experiments in the section simulator and compare with the paper.

A thin command line over :mod:`cell.bench.calibration`: toppling (bottom2side, side2top, top2side per
shoe type) with the primitives the planners command, driven by the planner's own plan (or, with
``--paths section``, by the section-plane paths built from the same parameters; :mod:`cell.bench.experiments`), and
contact reorientation at offsets 5..25 mm as first and second shoe, each with randomised physical
parameters and a placement error drawn from the shoe file's ``placement_error_mm``. Prints sim vs
paper side by side and the mean absolute gap in percentage points over every cell the paper reports.

    .venv/bin/python scripts/calibrate_sim.py [--trials 40] [--seed 0] [--paths planned|section] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from cell.bench import calibration


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON list instead")
    parser.add_argument("--paths", choices=calibration.PATHS, default="planned",
                        help="toppling finger paths: the planner's plans (default) or the section-plane generator")
    args = parser.parse_args()
    t0 = time.perf_counter()
    rows = calibration.calibration_table(args.trials, args.seed, paths=args.paths)
    gap = calibration.mean_abs_gap(rows)
    if args.json:
        print(json.dumps({"rows": rows, "mean_abs_gap": gap, "trials": args.trials, "seed": args.seed,
                          "paths": args.paths}))
        return 0
    print(calibration.format_table(rows))
    scored = sum(r["scored"] for r in rows)
    print(f"\nmean absolute gap over {scored} paper cells: {gap:.1f} percentage points "
          f"({args.trials} trials per cell, seed {args.seed}, {args.paths} toppling paths, "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
