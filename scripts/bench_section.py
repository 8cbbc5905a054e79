"""Section episodes per second, headless, on one core (goal: >= 200).

Runs a mix of the paper's single experiments (cell.bench.experiments) (push from bottom, rotation from side and top, contact drop
as first and second shoe) with sampled parameters and prints episodes/s and steps/s.

    .venv/bin/python scripts/bench_section.py [--episodes 400]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cell.bench import experiments as ex
from domain import paper
from domain.catalogue import load_box, load_shoe
from domain.scene import ShoeState
from hal.sim import section as sec


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--shoe", default=None, help="shoe type NAME|PATH (default: the paper's first type)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    shoe = load_shoe(args.shoe or next(iter(paper.table("shoes"))))
    box = load_box(shoe.default_box)
    cut = sec.BoxSection.of(box)
    kinds = ("push", "side", "top", "drop", "drop2")
    sim_time = 0.0
    t0 = time.perf_counter()
    for i in range(args.episodes):
        kind = kinds[i % len(kinds)]
        params = sec.sample_params(shoe, rng, box)
        if kind == "push":
            r = ex.topple(shoe, ShoeState.BOTTOM, params)
        elif kind == "side":
            r = ex.topple(shoe, ShoeState.SIDE, params)
        elif kind == "top":
            r = ex.topple(shoe, ShoeState.TOP, params)
        else:
            r = ex.drop(shoe, cut, 0.01, params, second=kind == "drop2")
        sim_time += r.time
    wall = time.perf_counter() - t0
    print(f"{args.episodes} section episodes in {wall:.2f} s: {args.episodes / wall:.0f} episodes/s on one core "
          f"({sim_time / sec.DT / wall:.0f} steps/s, mean simulated {sim_time / args.episodes:.2f} s per episode)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
