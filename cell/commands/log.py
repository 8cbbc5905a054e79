"""`cell log`: production figures from the production log (pairs per hour, success rate, failures, by shoe)."""

from __future__ import annotations

import argparse
import datetime as dt
import json
import re
import sys
import time
from pathlib import Path
from typing import Any

from cell.runtime.production_log import LOG_PATH_ENV, ProductionLog, ProductionLogError, default_log_path

_RELATIVE = re.compile(r"^(\d+(?:\.\d+)?)\s*([smhd])$")
_UNIT_S = {"s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "log", help="print production figures from the production log",
        description="Pairs per hour, success rate, failure reasons and figures by shoe type, read from the "
                    "controller's SQLite production log (changes no record; safe while the controller runs).")
    p.add_argument("--db", type=Path, default=None,
                   help=f"production log file (default ${LOG_PATH_ENV} or {default_log_path()})")
    p.add_argument("--since", type=parse_since, default=None, metavar="WHEN",
                   help="only cycles started since WHEN: a span back from now (30m, 8h, 7d), an ISO date or "
                        "time (2025-03-01, 2025-03-01T06:00, local time unless it has an offset), or epoch s")
    p.add_argument("--last", type=int, default=0, metavar="N", help="also list the last N cycles")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run)


def parse_since(text: str, now: float | None = None) -> float:
    """Epoch seconds from a ``--since`` value; ArgumentTypeError names what is wrong."""
    value = text.strip()
    m = _RELATIVE.match(value)
    if m:
        return (time.time() if now is None else now) - float(m.group(1)) * _UNIT_S[m.group(2)]
    try:
        return float(value)
    except ValueError:
        pass
    try:
        stamp = dt.datetime.fromisoformat(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--since {text!r}: expected a span back from now (30m, 8h, 7d), an ISO date/time or epoch "
            "seconds") from None
    return stamp.timestamp()  # a naive stamp is local time


def run(args: argparse.Namespace) -> int:
    path: Path = args.db if args.db is not None else default_log_path()
    if args.last < 0:
        print(f"cell log: --last must be 0 or more, got {args.last}", file=sys.stderr)
        return 2
    try:
        with ProductionLog(path, create=False) as log:
            figures = log.figures(since=args.since)
            recent = log.cycles(since=args.since)[-args.last:] if args.last else []
            steps = {c.id: log.steps(c.id) for c in recent}
    except ProductionLogError as exc:
        hint = ("; `cell run` records every pair there unless given --no-log (or --log PATH: read it with "
                "cell log --db PATH)") if not path.is_file() else ""
        print(f"cell log: {exc}{hint}", file=sys.stderr)
        return 2
    if args.json:
        out: dict[str, Any] = {"schema": "shoepack.production_figures/1", "db": str(path), **figures}
        if args.last:
            out["recent"] = [{**c.__dict__, "outcome": None if c.outcome is None else str(c.outcome),
                              "steps": [{"skill": s.skill, "result": s.result, "message": s.message}
                                        for s in steps[c.id]]} for c in recent]
        print(json.dumps(out, indent=2))
        return 0
    print(format_figures(figures, path))
    for c in recent:
        when = dt.datetime.fromtimestamp(c.started_at).isoformat(timespec="seconds")
        trail = " ".join(f"{s.skill}:{s.result}" for s in steps[c.id])
        why = f" ({c.failure_reason})" if c.failure_reason else ""
        print(f"  #{c.id} {when} {c.shoe_type} {c.initial_combo} -> {c.outcome or 'open'}{why} [{trail}]")
    return 0


def format_figures(f: dict[str, Any], path: Path) -> str:
    """The figures as the table ``cell log`` prints."""
    since = "" if f["since"] is None else \
        f" since {dt.datetime.fromtimestamp(f['since']).isoformat(timespec='seconds')}"
    lines = [f"production log {path}{since}",
             f"  cycles            {f['cycles']} ended, {f['open_cycles']} open",
             f"  pairs packed      {f['pairs_packed']}",
             f"  success rate      {_pct(f['success_rate'])}",
             f"  pairs per hour    {_num(f['pairs_per_hour'], 1)} (over {f['span_h']:.2f} h)",
             f"  robot time        {_num(f['mean_robot_time_s'], 1)} s per packed pair",
             f"  retries, topples  {_num(f['mean_retries'], 2)}, {_num(f['mean_toppling_count'], 2)} per cycle"]
    shown = [f"{k} {v}" for k, v in f["outcomes"].items() if v]
    lines.append(f"  outcomes          {', '.join(shown) if shown else '-'}")
    if f["failure_reasons"]:
        lines.append("  failure reasons")
        lines += [f"    {n:5d}  {reason}" for reason, n in f["failure_reasons"].items()]
    if f["by_shoe_type"]:
        lines.append(f"  {'by shoe type':<20}{'cycles':>7}{'packed':>8}{'rate':>9}{'robot s':>9}")
        for shoe, g in f["by_shoe_type"].items():
            lines.append(f"    {shoe:<18}{g['cycles']:>7}{g['success']:>8}{_pct(g['success_rate']):>9}"
                         f"{_num(g['mean_robot_time_s'], 1):>9}")
    return "\n".join(lines)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.1f} %"


def _num(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"
