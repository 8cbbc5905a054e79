"""Benchmark of the skill planners: planning time (IK + trajectories + checks) and robot time per skill.

    .venv/bin/python scripts/bench_skills.py [--repeats 200] [--speed-scale 0.5] [--sim-matrix 10]
                                             [--side-topple auto|paper|slender]

Planning is timed on oracle perceptions of scenes from hal.sim's CellWorld reset (random poses in the shoe
area, seeded); the arm starts at HOME_Q. ``--sim-matrix N`` also executes every skill N times per shoe type in
the simulated cell and prints how often the physics produced the expected state (the calibration table of
docs/skills.md). topple_side gets what the product commands: the shoe type's tree file's ``side_topple``
through the station's skill backend (cell.station.planner_params; ``auto`` where a type has no tree
file), unless ``--side-topple`` names another; the output says which calibration was commanded.
"""

from __future__ import annotations

import argparse
import functools
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from cell.station import planner_params
from domain.catalogue import default_shoe, load_box, load_shoe, paper_shoes
from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from hal.robot import HOME_Q, default_robot
from hal.sim.world import CellWorld
from perception.oracle import oracle_perception
from skills.contact_place import plan_contact_place
from skills.params import (
    TOP_TOPPLE,
    ContactPlaceParams,
    PickPlaceParams,
    PushParams,
    SideRotation,
    ToppleParams,
)
from skills.place import first_shoe_x_axis, plan_place_first, plan_place_second
from skills.plan import MotionPlan, SkillContext
from skills.push import plan_push
from skills.results import SkillPlanningError
from skills.topple import plan_topple_side, plan_topple_top
from skills.trajectory import DEFAULT_SPEED_SCALE
from trees.loader import load_tree

Planner = Callable[[SkillContext, PerceivedShoe], MotionPlan]


def product_side_topple(shoe_type: str, speed: float, choice: str | None) -> tuple[ToppleParams, str]:
    """topple_side's parameters as the station's skill backend builds them for ``shoe_type``'s tree file
    (at ``speed``; ``choice`` replaces the file's side_topple), and where the choice came from."""
    try:
        tree = load_tree(shoe_type, overrides={"speed_scale": speed})
    except FileNotFoundError:
        rotation = SideRotation(choice or SideRotation.AUTO)
        source = "--side-topple, not the product's" if choice else "no tree file: the default, as the product"
        return ToppleParams(speed_scale=speed, side_rotation=rotation), f"side_topple {rotation} ({source})"
    params = tree.params if choice is None else tree.params.replace(side_topple=choice)
    source = "--side-topple, not the product's" if choice else f"trees/data/{tree.path.name}, as the product"
    topple = planner_params(params)["topple_side"]
    assert isinstance(topple, ToppleParams), topple
    return topple, f"side_topple {params.side_topple} ({source})"


def commanded(plan: MotionPlan) -> str:
    """The side -> top calibration a topple_side plan used (its notes)."""
    n = plan.notes
    return (f"contact_inset {n['contact_inset'] * 1000:.0f} mm, press_depth {n['press_depth'] * 1000:.0f} mm, "
            f"overshoot {n['overshoot']:.1f}")


def _cases(speed: float, ts: ToppleParams) -> dict[str, tuple[str, ShoeState, Planner]]:
    pp, cp = PickPlaceParams(speed_scale=speed), ContactPlaceParams(speed_scale=speed)
    tt, pu = replace(TOP_TOPPLE, speed_scale=speed), PushParams(speed_scale=speed)
    fx = np.array([1.0, 0.0, 0.0])
    return {
        "place_first": (
            "side+side-io",
            ShoeState.SIDE,
            lambda c, s: plan_place_first(c, s, pp),
        ),
        "place_second": (
            "side+side-io",
            ShoeState.SIDE,
            lambda c, s: plan_place_second(c, s, _second_x(c, s), pp),
        ),
        "contact_place": ("top+top", ShoeState.TOP, lambda c, s: plan_contact_place(c, s, fx, params=cp)),
        "push": ("bottom+bottom", ShoeState.BOTTOM, lambda c, s: plan_push(c, s, VisibleSide.INSIDE, pu)),
        "topple_side": ("side+side-io", ShoeState.SIDE, lambda c, s: plan_topple_side(c, s, params=ts)),
        "topple_top": ("top+top", ShoeState.TOP, lambda c, s: plan_topple_top(c, s, VisibleSide.INSIDE, tt)),
    }


def _second_x(ctx: SkillContext, shoe: PerceivedShoe) -> np.ndarray:
    """A first-shoe X axis this shoe can pair with (so the benchmark times a plan, not a refusal)."""
    first = plan_place_first(ctx, shoe)
    return first_shoe_x_axis(first)


def _plan_second(ctx: SkillContext, shoe: PerceivedShoe, *, x_first: NDArray[np.float64],
                 params: PickPlaceParams) -> MotionPlan:
    return plan_place_second(ctx, shoe, x_first, params)


def bench_planning(repeats: int, speed: float, shoe_type: str, side_topple: str | None) -> None:
    robot = default_robot()
    model = load_shoe(shoe_type)
    world = CellWorld(model, load_box(model.default_box), robot, seed=0)
    ts, source = product_side_topple(shoe_type, speed, side_topple)
    print(
        f"planning time per skill ({shoe_type}, {repeats} scenes, best of 3 per scene, speed scale {speed}); "
        "robot time of the plan"
    )
    print(f"{'skill':24s} {'median ms':>9s} {'p99 ms':>7s} {'robot s':>8s} {'refused':>8s}")
    side_calibrations: set[str] = set()
    for name, (combo, state, planner) in _cases(speed, ts).items():
        if not all(model.has_state(part.split("-")[0]) for part in combo.split("+")):
            print(f"{name:24s} n/a: {shoe_type} has no stable state for {combo}")
            continue
        times: list[float] = []
        robot_s: list[float] = []
        refused = 0
        for seed in range(repeats):
            world.reset(combo, seed=seed)
            per = oracle_perception(world.snapshot())
            shoe = next(s for s in per.shoes if s.state is state)
            ctx = SkillContext(per, np.array(HOME_Q), robot)
            if name == "place_second":
                fx = _second_x(ctx, shoe)
                planner = functools.partial(_plan_second, x_first=fx, params=PickPlaceParams(speed_scale=speed))
            best = math.inf
            try:
                for _ in range(3):  # best of three: the machine is shared, preemption is not planning time
                    t0 = time.perf_counter()
                    plan = planner(ctx, shoe)
                    best = min(best, (time.perf_counter() - t0) * 1000.0)
            except SkillPlanningError:
                refused += 1
                continue
            times.append(best)
            robot_s.append(plan.robot_time_s)
            if name == "topple_side":
                side_calibrations.add(commanded(plan))
        if not times:
            print(f"{name:24s} all {refused} refused")
            continue
        p99 = float(np.percentile(times, 99))
        print(
            f"{name:24s} {statistics.median(times):9.2f} {p99:7.2f} {statistics.median(robot_s):8.2f} "
            f"{refused:8d}"
        )
    print(f"topple_side commanded: {source} -> {'; '.join(sorted(side_calibrations)) or 'no plan'}")


def sim_matrix(n: int, side_topple: str | None) -> None:
    from cell.bench.skill_cell import SimCell, sim_cell

    def attempt(cell: SimCell, planner: Planner, name: str) -> MotionPlan | None:
        try:
            plan, _ = cell.run(planner, name)
        except SkillPlanningError:
            return None
        return plan

    print(
        f"\nsimulated outcomes per shoe type ({n} seeds each): expected state reached / tried "
        "(refused plans count as failures, in brackets); side->top as the product commands it"
    )
    for shoe_type in paper_shoes():
        model = load_shoe(shoe_type)
        ts, source = product_side_topple(shoe_type, DEFAULT_SPEED_SCALE, side_topple)
        side_calibrations: set[str] = set()
        row: dict[str, list[bool]] = {}
        refused: dict[str, int] = {}

        def record(
            key: str,
            ok: bool,
            plan: object,
            row: dict[str, list[bool]] = row,
            refused: dict[str, int] = refused,
        ) -> None:
            row.setdefault(key, []).append(ok)
            refused[key] = refused.get(key, 0) + (plan is None)

        for seed in range(n):
            want = VisibleSide.INSIDE if seed % 2 == 0 else VisibleSide.OUTSIDE
            cell = sim_cell(shoe_type, "top+top", seed)
            plan = attempt(cell, functools.partial(plan_topple_top, want_visible=want), "left")
            t = cell.truth("left")
            record("top->side", t.state is ShoeState.SIDE and t.visible_side is want, plan)
            cell = sim_cell(shoe_type, "side+side-io", seed)
            plan = attempt(cell, functools.partial(plan_topple_side, params=ts), "left")
            record("side->top", cell.truth("left").state is ShoeState.TOP, plan)
            if plan is not None:
                side_calibrations.add(commanded(plan))
            if model.has_state("bottom"):
                cell = sim_cell(shoe_type, "bottom+bottom", seed)
                plan = attempt(cell, functools.partial(plan_push, want_visible=want), "left")
                t = cell.truth("left")
                record("bottom->side", t.state is ShoeState.SIDE and t.visible_side is want, plan)
            cell = sim_cell(shoe_type, "side+side-io", seed)
            first = attempt(cell, plan_place_first, "left")
            plan = (
                None
                if first is None
                else attempt(
                    cell,
                    functools.partial(plan_place_second, first_x_axis=first_shoe_x_axis(first)),
                    "right",
                )
            )
            record("pair side+side", cell.world.checks()["packed"], plan)
            cell = sim_cell(shoe_type, "top+top", seed)
            plan = attempt(cell, lambda c, s: plan_contact_place(c, s, np.array([1.0, 0.0, 0.0])), "left")
            t = cell.truth("left")
            record(
                "contact (empty box)",
                t.in_box and t.state is ShoeState.SIDE and float(t.pose.z_axis @ cell.world.box.y_axis) > 0.7,
                plan,
            )
            cell = sim_cell(shoe_type, "top+side", seed)
            names = {str(s.state): s.name for s in cell.world.snapshot().shoes}
            first = attempt(cell, plan_place_first, names["side"])
            plan = (
                None
                if first is None
                else attempt(
                    cell, functools.partial(plan_contact_place, first_x_axis=first_shoe_x_axis(first)), names["top"]
                )
            )
            record("pair side+contact", cell.world.checks()["packed"], plan)
        print(
            f"{shoe_type:10s} " + "  ".join(f"{k} {sum(v)}/{len(v)} ({refused[k]})" for k, v in row.items())
        )
        print(f"{'':10s} side->top commanded: {source} -> {'; '.join(sorted(side_calibrations)) or 'no plan'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--speed-scale", type=float, default=0.5)
    parser.add_argument("--shoe", default=default_shoe(), help="shoe type (default: the catalogue's default_shoe)")
    parser.add_argument("--sim-matrix", type=int, default=0, metavar="N")
    parser.add_argument("--side-topple", choices=[str(c) for c in SideRotation], default=None,
                        help="topple_side's rotation instead of the tree file's side_topple (default: the tree's)")
    args = parser.parse_args()
    if not 0 < args.speed_scale <= 1 or not math.isfinite(args.speed_scale):
        parser.error("--speed-scale must be in (0, 1]")
    bench_planning(args.repeats, args.speed_scale, args.shoe, args.side_topple)
    if args.sim_matrix:
        sim_matrix(args.sim_matrix, args.side_topple)


if __name__ == "__main__":
    main()
