"""Section episodes per second, headless, on one core (goal: >= 200).

Runs a mix of the nominal experiments (push from bottom, rotation from side and top, contact drop
as first and second shoe) with sampled parameters and prints episodes/s and steps/s.

    .venv/bin/python scripts/bench_section.py [--episodes 400]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from domain.catalogue import load_box, load_shoe
from domain.scene import ShoeState
from hal.sim import section as sec


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=400)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    shoe = load_shoe("sports")
    box = load_box("sports")
    cut = sec.BoxSection.of(box)
    kinds = ("push", "side", "top", "drop", "drop2")
    sim_time = 0.0
    t0 = time.perf_counter()
    for i in range(args.episodes):
        kind = kinds[i % len(kinds)]
        params = sec.sample_params(shoe, rng, box)
        if kind == "push":
            r = sec.topple(shoe, ShoeState.BOTTOM, params)
        elif kind == "side":
            r = sec.topple(shoe, ShoeState.SIDE, params)
        elif kind == "top":
            r = sec.topple(shoe, ShoeState.TOP, params)
        else:
            r = sec.drop(shoe, cut, 0.01, params, second=kind == "drop2")
        sim_time += r.time
    wall = time.perf_counter() - t0
    print(f"{args.episodes} section episodes in {wall:.2f} s: {args.episodes / wall:.0f} episodes/s on one core "
          f"({sim_time / sec.DT / wall:.0f} steps/s, mean simulated {sim_time / args.episodes:.2f} s per episode)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
