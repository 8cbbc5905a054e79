"""Run the paper's reorientation experiments in the section simulator and compare with the paper.

A thin command line over :mod:`hal.sim.calibration`: toppling (bottom2side, side2top, top2side per
shoe type) with the nominal primitives of hal.sim.section, and contact reorientation at offsets
5..25 mm as first and second shoe, each with randomised physical parameters and a placement error
drawn from the shoe file's ``placement_error_mm``. Prints sim vs paper side by side and the mean
absolute gap in percentage points over every cell the paper reports. Before that it checks that
the section's nominal motions are the ones skills/ commands (warnings otherwise).

    .venv/bin/python scripts/calibrate_sim.py [--trials 40] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hal.sim import calibration
from hal.sim import section as sec


def _check_against_skills() -> list[str]:
    """The section's nominal motions must be the ones skills/ commands: same arc, same parameters."""
    from domain.toppling import gripper_arc
    from skills.params import (
        SIDE_TOPPLE,
        SLENDER_ASPECT,
        SLENDER_SIDE_TOPPLE,
        TOP_TOPPLE,
        ContactPlaceParams,
        PushParams,
    )

    problems = []
    arc = gripper_arc(np.array([-0.04, 0.09]), 1.1, 0.2)
    centre, phi0, phi1 = sec.gripper_arc(np.array([-0.04, 0.09]), 1.1, 0.2)
    same = (np.allclose(arc.center, centre) and np.isclose(arc.phi_start, phi0)
            and np.isclose(arc.phi_end, phi1))
    if not same:
        problems.append("section.gripper_arc differs from domain.toppling.gripper_arc")
    if not np.isclose(sec.SLENDER_ASPECT, SLENDER_ASPECT):
        problems.append("section SLENDER_ASPECT differs from skills' SLENDER_ASPECT")
    for ours, theirs in ((sec.SIDE_ROTATION, SIDE_TOPPLE), (sec.SLENDER_SIDE_ROTATION, SLENDER_SIDE_TOPPLE),
                         (sec.TOP_ROTATION, TOP_TOPPLE)):
        for key in ("contact_inset", "press_depth", "overshoot", "approach_distance", "retreat_height"):
            if not np.isclose(getattr(ours, key), getattr(theirs, key)):
                problems.append(f"section rotation {key}={getattr(ours, key)} "
                                f"but skills uses {getattr(theirs, key)}")
    push = PushParams()
    for ours_key, theirs_key in (("clearance", "clearance"), ("height_fraction", "push_height_fraction"),
                                 ("past_midline", "push_past_midline")):
        if not np.isclose(getattr(sec.PushMotion(), ours_key), getattr(push, theirs_key)):
            problems.append(f"section push {ours_key} differs from skills' {theirs_key}")
    if not np.isclose(sec.RIM_GAP, ContactPlaceParams().rim_gap):
        problems.append("section RIM_GAP differs from skills' ContactPlaceParams.rim_gap")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON list instead")
    args = parser.parse_args()
    for problem in _check_against_skills():
        print(f"WARNING: {problem}")
    t0 = time.perf_counter()
    rows = calibration.calibration_table(args.trials, args.seed)
    gap = calibration.mean_abs_gap(rows)
    if args.json:
        print(json.dumps({"rows": rows, "mean_abs_gap": gap, "trials": args.trials, "seed": args.seed}))
        return 0
    print(calibration.format_table(rows))
    scored = sum(r["scored"] for r in rows)
    print(f"\nmean absolute gap over {scored} paper cells: {gap:.1f} percentage points "
          f"({args.trials} trials per cell, seed {args.seed}, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
