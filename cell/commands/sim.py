"""`cell sim topple|drop|shove`: run one simulator experiment and write a picture of it.

``cell sim topple --shoe NAME --from bottom --out strip.png`` runs the toppling primitive the
planners command (push from the bottom state, the rotation action from side or top) on its
section-plane path (``--paths planned``: the real planner's plan; cell.bench.experiments); ``cell sim drop --shoe NAME --offset 10 [--second]
--out drop.png`` releases a top-state shoe on the box rim (contact reorientation); ``cell sim shove --shoe NAME
--gap 20 --out plan.png`` pushes a sole-up shoe into its partner on the simulated station and draws both
footprints before and after in plan (hal.sim.plan_contact). Each prints the outcome; ``--seed`` samples the physical parameters (omit it for
the catalogue means). An output ending in .gif is an animation, otherwise a PNG strip.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from cell.bench import experiments as ex
from domain.catalogue import CatalogueError, ShoeModel, load_box, load_shoe
from domain.scene import ShoeState
from hal.sim import section as sec


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser("sim", help="run one section-simulator experiment and draw it",
                              description="Cross-section simulator experiments (docs/simulator.md).")
    sub = p.add_subparsers(dest="sim_command", metavar="EXPERIMENT", required=True)
    top = sub.add_parser("topple", help="nominal toppling primitive from a rest state")
    top.add_argument("--from", dest="from_state", choices=[str(s) for s in ShoeState], required=True)
    top.add_argument("--direction", type=int, choices=(-1, 1), default=1,
                     help="roll towards section +y (1) or -y (-1); from the side state +1 rolls onto the sole")
    top.add_argument("--offset", type=float, default=0.0, help="placement error of the path, mm along y")
    top.add_argument("--paths", choices=("section", "planned"), default="section",
                     help="finger path: the section-plane generator (default) or the real planner's plan "
                          "(towards +y only)")
    top.set_defaults(func=_topple)
    drop = sub.add_parser("drop", help="contact reorientation: release a top-state shoe on the box rim")
    drop.add_argument("--offset", type=float, default=None, help="mm inside the rim (default: the shoe file's)")
    drop.add_argument("--second", action="store_true", help="with the first shoe already packed in the box")
    drop.add_argument("--box", default=None, help="box NAME|PATH (default: the shoe's default box)")
    drop.set_defaults(func=_drop)
    shove = sub.add_parser("shove", help="a push that rolls a sole-up shoe into its partner lying beside it (plan view)")
    shove.add_argument("--gap", type=float, default=20.0, help="mm between the two footprints before (default 20)")
    shove.set_defaults(func=_shove)
    for q in (top, drop, shove):
        q.add_argument("--shoe", required=True, help="shoe type NAME|PATH")
        q.add_argument("--seed", type=int, default=None, help="sample physical parameters with this seed")
        q.add_argument("--out", type=Path, default=None, help="write a PNG strip (or .gif animation) here")
        q.add_argument("--frames", type=int, default=8, help="frames in the PNG strip")
        q.add_argument("--json", action="store_true", help="print the outcome as JSON")


def _params(shoe: ShoeModel, seed: int | None, box: object = None) -> sec.SectionParams:
    if seed is None:
        return sec.nominal_params(shoe, box)  # type: ignore[arg-type]
    return sec.sample_params(shoe, np.random.default_rng(seed), box)  # type: ignore[arg-type]


def _report(args: argparse.Namespace, shoe: ShoeModel, result: sec.SectionResult, title: str) -> int:
    outcome = {"shoe": shoe.name, "experiment": title, "state": str(result.state), "label": result.label,
               "placement": result.placement, "roll_deg": float(np.degrees(result.pose.roll)),
               "settled": result.settled, "time_s": result.time}
    if args.out is not None:
        from hal.sim.pictures import save_strip

        outcome["picture"] = str(save_strip(shoe, result, args.out, frames=args.frames,
                                            title=f"{shoe.name} {title}: {result.label}, {result.placement}"))
    if args.json:
        print(json.dumps(outcome))
    else:
        print(describe(outcome))
    return 0


def _shove(args: argparse.Namespace) -> int:
    from cell.bench.shoes_meet import push_into_partner

    try:
        meeting = push_into_partner(args.shoe, args.gap / 1000.0, seed=0 if args.seed is None else args.seed)
    except (CatalogueError, ValueError) as exc:
        print(f"error: {exc}")
        return 2
    pushed, partner = meeting.names
    shoved = meeting.shoved
    moved = (f"{partner} shoved {shoved['moved_mm']:.0f} mm, turned {shoved['turned_deg']:.1f} deg"
             if shoved else f"{partner} not touched")
    outcome: dict[str, object] = {"shoe": meeting.shoe_type, "experiment": f"push into the partner {args.gap:g} mm away",
                                  "pushed_state": meeting.pushed_state, "shoved": shoved,
                                  "gap_after_mm": round(meeting.gap_after * 1000, 1)}
    if args.out is not None:
        from hal.sim.pictures import save_plan

        outcome["picture"] = str(save_plan(meeting.before, meeting.after, meeting.names, meeting.box_walls, args.out,
                                           f"{meeting.shoe_type}: {pushed} pushed to {meeting.pushed_state}; {moved}"))
    if args.json:
        print(json.dumps(outcome))
    else:
        text = (f"{meeting.shoe_type}, {outcome['experiment']}: {pushed} ends {meeting.pushed_state}; {moved}; "
                f"footprints {meeting.gap_after * 1000:.1f} mm apart after")
        print(text + (f"\npicture: {outcome['picture']}" if "picture" in outcome else ""))
    return 0


_PLACEMENTS = {"table": "on the table", "in_box": "in the box", "on_edge": "on the box's edge",
               "fell_off": "off the table"}


def describe(outcome: dict[str, object]) -> str:
    """The outcome for a person: rounded numbers with their units, the picture's path on its own line."""
    settled = f"settled after {outcome['time_s']:.2f} s" if outcome["settled"] else \
        f"still moving after {outcome['time_s']:.2f} s"
    where = _PLACEMENTS.get(str(outcome["placement"]), str(outcome["placement"]))
    text = (f"{outcome['shoe']}, {outcome['experiment']}: {outcome['label']} ({outcome['state']} state) {where}, "
            f"rolled {outcome['roll_deg']:.1f} deg, {settled}")
    return text + (f"\npicture: {outcome['picture']}" if "picture" in outcome else "")


def _topple(args: argparse.Namespace) -> int:
    try:
        shoe = load_shoe(args.shoe)
    except CatalogueError as exc:
        print(f"error: {exc}")
        return 2
    state = ShoeState(args.from_state)
    if not shoe.has_state(str(state)):
        print(f"error: shoe type {shoe.name!r} has no stable {state} state")
        return 2
    params = _params(shoe, args.seed)
    if args.paths == "planned":
        if args.direction != 1:
            print("error: --paths planned topples towards +y only (--direction 1)")
            return 2
        result = ex.planned_topple_episode(shoe, state, params, offset=args.offset / 1000.0, trace=True)
    else:
        result = ex.topple(shoe, state, params, direction=args.direction, offset=args.offset / 1000.0, trace=True)
    return _report(args, shoe, result, f"topple from {state}")


def _drop(args: argparse.Namespace) -> int:
    try:
        shoe = load_shoe(args.shoe)
        box = load_box(args.box or shoe.default_box)
    except CatalogueError as exc:
        print(f"error: {exc}")
        return 2
    offset = shoe.contact_offset if args.offset is None else args.offset / 1000.0
    result = ex.drop(shoe, sec.BoxSection.of(box), offset, _params(shoe, args.seed, box), second=args.second,
                      trace=True)
    which = "second" if args.second else "first"
    return _report(args, shoe, result, f"drop {which} shoe at {offset * 1000:.0f} mm "
                                       f"({'ok' if ex.drop_succeeded(result) else 'failed'})")
