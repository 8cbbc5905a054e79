"""`cell bench SUITE --out DIR`: measure the controller against the paper and write a report.

Writes ``results.jsonl`` (every trial, appended as it finishes: a killed run resumes), ``results.json``
(the summary rows), ``report.md`` and PNG plots into DIR; with ``--perception keypointnet`` the failed
closed-loop pairs are run again, recorded under ``DIR/failed/`` (cell/bench/suites.py,
``record_failures``). Not a test: it measures and prints.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

SUITES = ("packing", "counts", "reorient", "perception", "timing", "all")


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser("bench", help="reproduce the paper's tables in simulation and write a report",
                              description=__doc__)
    p.add_argument("suite", choices=SUITES)
    p.add_argument("--out", required=True, type=Path, help="output directory (reused to resume)")
    p.add_argument("--trials", type=int, default=10, help="trials per cell (default 10)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes (default: cores)")
    p.add_argument("--shoes", default=None,
                   help="comma-separated shoe types, each with its tree file (default: the catalogue's paper_shoes; "
                        "counts and timing: the first, or the catalogue's default_shoe)")
    p.add_argument("--combos", default=None, help="comma-separated combinations (default: all seven)")
    p.add_argument("--perception", choices=("keypointnet", "oracle"), default=None,
                   help="packing suite: perception the trees run on (default oracle, the simulator's ground "
                        "truth); timing suite: perception to time (default keypointnet when its weights are "
                        "shipped)")
    p.add_argument("--noise-m", type=float, default=0.0,
                   help="packing suite with oracle perception: Gaussian keypoint noise of this standard deviation "
                        "in metres (e.g. 0.005), seeded per trial (default 0, the exact truth)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Exit 0 with the report written; 2 for bad input (a shoe type, a file); 1 when a trial failed or hung."""
    from cell.bench.runner import TrialError

    if args.trials < 1:
        print("cell bench: --trials must be at least 1", file=sys.stderr)
        return 2
    if not 0.0 <= args.noise_m <= 0.05:
        print(f"cell bench: --noise-m {args.noise_m}: expected 0 to 0.05 m", file=sys.stderr)
        return 2
    try:
        return _run(args)
    except (ValueError, FileNotFoundError) as exc:  # a catalogue entry, a tree file, a combination
        print(f"cell bench: {exc}", file=sys.stderr)
        return 2
    except (TrialError, TimeoutError) as exc:
        print(f"cell bench: {exc}; the trials that ended are kept in {args.out}/results.jsonl (a rerun resumes)",
              file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    from cell.bench import report, suites
    from cell.bench.runner import run_trials
    from cell.bench.store import ResultStore
    from cell.runtime.causes import cause_markdown, cause_table

    shoes = tuple(args.shoes.split(",")) if args.shoes else suites.paper_shoes()
    single = shoes[0] if args.shoes else suites.default_shoe()  # the counts and timing suites' one type
    combos = tuple(args.combos.split(",")) if args.combos else None
    args.out.mkdir(parents=True, exist_ok=True)
    store = ResultStore(args.out / "results.jsonl")
    sections: list[str] = []
    summary: dict[str, Any] = {}
    started = time.monotonic()

    if args.suite in ("packing", "all"):
        perception = args.perception or "oracle"
        specs = suites.packing_specs(args.trials, args.seed, shoes, combos, perception, args.noise_m)
        run_trials(specs, suites.pack_trial, store, args.jobs, "packing", not args.no_progress)
        records = [r for r in store.records() if r["spec"]["suite"] == "packing"
                   and r["spec"].get("perception", "oracle") == perception
                   and r["spec"].get("noise_m", 0.0) == args.noise_m]
        if args.noise_m:
            perception += f" with {args.noise_m * 1000:g} mm keypoint noise"
        rows = report.packing_rows(records)
        report.plot_packing(rows, args.out / "packing.png")
        summary["packing"] = rows
        if perception == "keypointnet":  # the failed pairs again, recorded: the frames where they went wrong
            suites.record_failures(records, args.out / "failed")
        causes = cause_table(r["result"] for r in records if r["spec"]["mode"] == "closed_loop")
        summary["packing_failure_causes"] = causes
        sections.append(f"## Packing success (simulation, perception {perception}) vs the paper\n\n" + _packing_goal(rows) + "\n\n"
                        + report.packing_markdown(rows) + "\n\n![packing](packing.png)\n\n"
                        + "### Failed closed-loop pairs by cause (cell/runtime/causes.py)\n\n" + cause_markdown(causes))
    if args.suite in ("counts", "all"):
        specs = suites.counts_specs(args.seed, shoe=single)
        run_trials(specs, suites.pack_trial, store, args.jobs, "counts", not args.no_progress)
        records = [r for r in store.records() if r["spec"]["suite"] == "counts"]
        sections.append("## Toppling counts to a placeable pair (runs without retries)\n\n"
                        + report.counts_markdown(records))

    if args.suite in ("reorient", "all"):
        sections.append(_reorient(args, summary))
    if args.suite in ("perception", "all"):
        from perception.evaluate import evaluate_synthetic

        result = evaluate_synthetic(max(40, 10 * args.trials), seed=args.seed + 7)
        summary["perception"] = result
        sections.append("## Perception vs the paper\n\n" + report.perception_markdown(result))

    if args.suite in ("timing", "all"):
        from cell.bench.timing import time_pairs, timing_markdown
        from cell.station import shipped_weights

        perception = args.perception or ("keypointnet" if shipped_weights() is not None else "oracle")
        result = time_pairs(single, combos or ("top+side", "side+side-same", "bottom+bottom"), args.seed,
                            perception)
        summary["timing"] = result
        sections.append("## Timing of a cycle\n\n" + timing_markdown(result))

    elapsed = time.monotonic() - started
    header = (f"# cell bench {args.suite}\n\ntrials per cell: {args.trials}, first seed {args.seed}, jobs "
              f"{args.jobs}, this run {elapsed:.0f} s wall.\n")
    if len(summary) > 1:
        header += "\n" + _summary_table(summary) + "\n"
    (args.out / "report.md").write_text(header + "\n" + "\n\n".join(sections) + "\n", encoding="utf-8")
    (args.out / "results.json").write_text(json.dumps(summary, indent=1, default=list), encoding="utf-8")
    print(f"wrote {args.out / 'report.md'}")
    return 0


def _summary_table(summary: dict[str, Any]) -> str:
    """One line per measured goal, for the top of a multi-suite report."""
    lines = ["| what | measured | goal or paper |", "|---|---|---|"]
    if "packing" in summary:
        closed = [r for r in summary["packing"] if r["mode"] == "closed_loop" and r["paper"] is not None]
        opened = [r for r in summary["packing"] if r["mode"] == "open_loop" and r["paper"] is not None]
        if closed:
            at_goal = sum(r["success"] >= 0.99 for r in closed)
            worst = min(closed, key=lambda r: r["success"])
            lines.append(f"| packing, closed loop: cells at >= 99% | {at_goal}/{len(closed)} (lowest "
                         f"{worst['combo']}/{worst['shoe']} {100 * worst['success']:.0f}%) | every cell >= 99% |")
        if opened:
            mean_open = sum(r["success"] for r in opened) / len(opened)
            lines.append(f"| packing, open loop (the paper's planner), mean over cells | {100 * mean_open:.1f}% | "
                         "paper on hardware: 57.5-97.5% per combination |")
    if "reorient" in summary:
        lines.append(f"| reorientation primitives, mean gap to the paper | {summary['reorient']['mean_abs_gap_pp']:.1f} pp "
                     "| < 15 pp |")
    if "perception" in summary:
        p = summary["perception"]
        lines.append(f"| keypoint error (/ toe-heel) | {p['keypoint_error']:.4f} | paper 0.01774 |")
    if "timing" in summary:
        t = summary["timing"]
        lines.append(f"| controller overhead / robot motion time | {100 * t['controller_overhead_share']:.2f}% | < 5% |")
        lines.append(f"| packing tree tick (median) | {t['tree_tick_poll_median_ms']:.3f} ms | < 1 ms |")
    return "\n".join(lines)


def _reorient(args: argparse.Namespace, summary: dict[str, Any]) -> str:
    """The paper's toppling and contact-at-offset experiments in the section simulator."""
    from cell.bench import calibration, report, suites

    trials = max(args.trials, 20)
    rows = calibration.calibration_table(trials, args.seed)
    gap = calibration.mean_abs_gap(rows)
    offsets = calibration.PAPER_CONTACT_OFFSETS_MM
    series = {shoe: {kind: [100 * calibration.contact_rate(shoe, o, kind == "second", trials, args.seed)
                            for o in offsets] for kind in ("first", "second")}
              for shoe in suites.paper_shoes()}
    report.plot_contact(series, offsets, args.out / "contact.png")
    summary["reorient"] = {"rows": rows, "mean_abs_gap_pp": gap, "contact_series": series}
    return ("## Reorientation primitives (section simulator) vs the paper\n\n"
            + report.reorient_markdown([dict(r) for r in rows], trials, gap) + "\n\n![contact](contact.png)")


def _packing_goal(rows: list[dict[str, Any]], goal: float = 0.99) -> str:
    """The 99 % goal, claimed only as far as the trials show it (cell.bench.stats.goal_verdict)."""
    from cell.bench.stats import goal_verdict

    closed = [r for r in rows if r["mode"] == "closed_loop" and r["paper"] is not None]
    head = f"Goal: closed-loop success >= {100 * goal:.0f}% in every cell the paper reports"
    if not closed:
        return f"{head}. (no such cell run)"
    verdicts = {id(r): goal_verdict(round(r["success"] * r["trials"]), r["trials"], goal) for r in closed}
    worst = min(closed, key=lambda r: r["wilson95"][0])
    if any(v == "not met" for v in verdicts.values()):
        failing = [r for r in closed if verdicts[id(r)] == "not met"]
        verdict = f"not met in {len(failing)} of {len(closed)} cells"
    elif all(v == "met" for v in verdicts.values()):
        verdict = "met"
    else:
        verdict = verdicts[id(worst)]
    lo, hi = worst["wilson95"]
    return (f"{head}: **{verdict}** (lowest: {worst['combo']} / {worst['shoe']} at {100 * worst['success']:.1f}% "
            f"of {worst['trials']}, 95% Wilson {100 * lo:.0f}-{100 * hi:.0f}%; a cell counts as met only when its "
            "Wilson lower bound reaches the goal).")


