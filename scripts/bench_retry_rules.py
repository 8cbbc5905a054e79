"""Benchmark of the retry rules (skills/retry.py): how often each skill reaches its goal planned as a first try
and as the retry after each kind of miss, in the simulated cell.

    .venv/bin/python scripts/bench_retry_rules.py [--scenes 40] [--shoes sports,leather] [--skills topple_side]

Each skill runs once per seeded scene (hal.sim's CellWorld reset, oracle perception, the shoe type's
tree parameters through cell.station.planner_params) for each plan: the first try, and the retry after
an ``unchanged`` and after an ``overdone`` miss. A rule earns its place when its retry turns first-try
misses into the goal without losing first-try hits. It measures and prints; it asserts nothing.
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Callable

from cell.bench.skill_cell import sim_cell
from cell.station import planner_params
from domain.catalogue import load_shoe, paper_shoes
from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from skills.plan import MotionPlan, SkillContext
from skills.push import plan_push
from skills.results import SkillPlanningError
from skills.retry import MissKind, Retry
from skills.topple import plan_topple_side, plan_topple_top
from trees.loader import load_tree

SKILL_SCENES = {"topple_side": ("side+side-io", ShoeState.TOP), "topple_top": ("top+top", ShoeState.SIDE),
                "push": ("bottom+bottom", ShoeState.SIDE)}
"""The combination each skill is tried in, and the state it aims for."""
RETRIES = {"first try": None, "after unchanged": Retry(1, MissKind.UNCHANGED),
           "after overdone": Retry(1, MissKind.OVERDONE)}


def _planner(skill: str, shoe_type: str, want: VisibleSide,
             retry: Retry | None) -> Callable[[SkillContext, PerceivedShoe], MotionPlan]:
    params = planner_params(load_tree(shoe_type).params)[skill]

    def plan(ctx: SkillContext, shoe: PerceivedShoe) -> MotionPlan:
        if skill == "topple_side":
            return plan_topple_side(ctx, shoe, params=params, retry=retry)  # type: ignore[arg-type]
        if skill == "topple_top":
            return plan_topple_top(ctx, shoe, want, params=params, retry=retry)  # type: ignore[arg-type]
        return plan_push(ctx, shoe, want, params, retry=retry)  # type: ignore[arg-type]

    return plan


def rates(skill: str, shoe_type: str, retry: Retry | None, scenes: int) -> Counter[str]:
    """Outcomes over ``scenes`` seeded scenes: goal, unchanged, overdone, refused."""
    combo, target = SKILL_SCENES[skill]
    out: Counter[str] = Counter()
    for seed in range(scenes):
        want = (VisibleSide.INSIDE, VisibleSide.OUTSIDE)[seed % 2]
        cell = sim_cell(shoe_type, combo, seed=seed)
        before = cell.truth("left")
        try:
            cell.run(_planner(skill, shoe_type, want, retry), "left")
        except SkillPlanningError:
            out["refused"] += 1
            continue
        after = cell.truth("left")
        if after.state is target and (skill == "topple_side" or after.visible_side is want):
            out["goal"] += 1
        elif (after.state, after.visible_side) == (before.state, before.visible_side):
            out["unchanged"] += 1
        else:
            out["overdone"] += 1
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--shoes", default=",".join(paper_shoes()))
    parser.add_argument("--skills", default=",".join(SKILL_SCENES))
    args = parser.parse_args()
    print(f"{'skill':12} {'shoe':10} {'plan':16} {'goal':>5} {'unchanged':>10} {'overdone':>9} {'refused':>8}")
    for skill in args.skills.split(","):
        combo, _ = SKILL_SCENES[skill]
        for shoe_type in args.shoes.split(","):
            model = load_shoe(shoe_type)
            if not all(model.has_state(s.split("-")[0]) for s in combo.split("+")):
                continue
            for name, retry in RETRIES.items():
                got = rates(skill, shoe_type, retry, args.scenes)
                print(f"{skill:12} {shoe_type:10} {name:16} {got['goal']:>5} {got['unchanged']:>10} "
                      f"{got['overdone']:>9} {got['refused']:>8}", flush=True)


if __name__ == "__main__":
    main()
