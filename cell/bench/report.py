"""Turn benchmark records into report.md tables and PNG plots."""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from cell.bench import paper
from cell.bench.stats import mean, percentile, wilson_interval

PACKING_COLUMNS = ("combo", "shoe", "mode", "trials", "success", "wilson95", "paper", "retries_mean",
                   "toppling_mean", "robot_time_mean_s", "robot_time_p95_s", "failures")


def _group(records: Iterable[dict[str, Any]], *keys: str) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        groups[tuple(r["spec"][k] for k in keys)].append(r["result"])
    return groups


def packing_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (combination, shoe, mode) with success, interval and the paper's figure."""
    rows = []
    for (combo, shoe, mode), results in sorted(_group(records, "combo", "shoe", "mode").items()):
        n = len(results)
        k = sum(1 for r in results if r.get("success"))
        lo, hi = wilson_interval(k, n)
        times = [float(r.get("robot_time_s", 0.0)) for r in results]
        failures = Counter(str(r.get("failure")) for r in results if not r.get("success"))
        rows.append({
            "combo": combo, "shoe": shoe, "mode": mode, "trials": n, "success": k / n, "wilson95": (lo, hi),
            "paper": paper.paper_packing_rate(combo, shoe),
            "retries_mean": mean([float(r.get("retries", 0)) for r in results]),
            "toppling_mean": mean([float(r.get("toppling_count", 0)) for r in results]),
            "robot_time_mean_s": mean(times), "robot_time_p95_s": percentile(times, 95),
            "failures": dict(failures.most_common(3)),
        })
    return rows


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def packing_markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| combination | shoe | mode | n | success | 95% Wilson | paper (hardware, open loop) | retries | "
             "topplings | robot time mean / p95 (s) | failures |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["wilson95"]
        fails = "; ".join(f"{k} x{v}" for k, v in r["failures"].items()) or "-"
        lines.append(f"| {r['combo']} | {r['shoe']} | {r['mode']} | {r['trials']} | {_pct(r['success'])} | "
                     f"{_pct(lo)}-{_pct(hi)} | {_pct(r['paper'])} | {r['retries_mean']:.2f} | "
                     f"{r['toppling_mean']:.2f} | {r['robot_time_mean_s']:.1f} / {r['robot_time_p95_s']:.1f} | "
                     f"{fails} |")
    return "\n".join(lines)


def plot_packing(rows: list[dict[str, Any]], out: Path) -> Path:
    """Success per combination and shoe: closed loop vs open loop vs the paper."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shoes = sorted({r["shoe"] for r in rows})
    combos = [c for c in paper.PACKING_SUCCESS_OF_10 if any(r["combo"] == c for r in rows)]
    fig, axes = plt.subplots(1, len(shoes), figsize=(4.5 * len(shoes), 4), squeeze=False, sharey=True)
    series: tuple[tuple[str, Callable[[str, str], float | None]], ...] = (
        ("closed loop (sim)", lambda c, s: _rate(rows, c, s, "closed_loop")),
        ("open loop (sim)", lambda c, s: _rate(rows, c, s, "open_loop")),
        ("paper (hardware)", paper.paper_packing_rate))
    for ax, shoe in zip(axes[0], shoes, strict=True):
        xs = range(len(combos))
        for offset, (label, pick) in enumerate(series):
            values = [pick(c, shoe) for c in combos]
            ax.bar([x + (offset - 1) * 0.27 for x in xs], [0 if v is None else 100 * v for v in values],
                   width=0.27, label=label)
        ax.set_xticks(list(xs), combos, rotation=45, ha="right", fontsize=8)
        ax.set_title(shoe)
        ax.set_ylim(0, 105)
    return _save(fig, axes, "packing success (%)", out)


def _save(fig: Any, axes: Any, ylabel: str, out: Path) -> Path:
    """Label the first panel, add the legend there, write the PNG and free the figure."""
    import matplotlib.pyplot as plt

    axes[0][0].set_ylabel(ylabel)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _rate(rows: list[dict[str, Any]], combo: str, shoe: str, mode: str) -> float | None:
    for r in rows:
        if (r["combo"], r["shoe"], r["mode"]) == (combo, shoe, mode):
            return float(r["success"])
    return None


def counts_markdown(records: list[dict[str, Any]]) -> str:
    """Toppling counts of runs that needed no retry, per combination, vs the paper's ablation table."""
    lines = ["| combination | with contact (sim) | paper | without contact (sim) | paper |", "|---|---|---|---|---|"]
    groups = _group(records, "combo", "contact")
    for combo in paper.PACKING_SUCCESS_OF_10:
        cells = []
        for contact, key in ((True, "with_contact"), (False, "without_contact")):
            clean = [r["toppling_count"] for r in groups.get((combo, contact), [])
                     if r.get("success") and not r.get("retries")]
            sim = "-" if not clean else "/".join(str(v) for v in sorted(set(clean)))
            cells += [sim, str(paper.TOPPLING_COUNTS[key][combo])]
        lines.append(f"| {combo} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reorient_markdown(rows: list[dict[str, Any]], trials: int, gap: float) -> str:
    """The paper's reorientation experiments, sim vs paper, with the sim's 95 % interval."""
    lines = [f"Mean absolute gap over the cells the paper reports: **{gap:.1f} pp** (goal < 15 pp), "
             f"{trials} trials per cell.", "",
             "| experiment | shoe | cell | sim | 95% Wilson | paper |", "|---|---|---|---|---|---|"]
    for r in rows:
        if r["sim"] is None:
            sim, ci = "n/a", "-"
        else:
            sim = f"{r['sim']:.0f}%"
            k = round(r["sim"] * trials / 100) if r["kind"] in ("toppling", "contact_first") else None
            ci = "-" if k is None else "{:.0f}-{:.0f}%".format(*(100 * v for v in wilson_interval(k, trials)))
        paper_cell = "n/a" if r["paper"] is None else f"{r['paper']:.0f}%"
        if r["paper"] is None and r.get("note"):
            paper_cell = r["note"]
        lines.append(f"| {r['kind']} | {r['shoe']} | {r['cell']} | {sim} | {ci} | {paper_cell} |")
    return "\n".join(lines)


def plot_contact(series: dict[str, dict[str, list[float]]], offsets: tuple[int, ...], out: Path) -> Path:
    """Contact reorientation success vs offset: first shoe, second shoe, and the paper's first shoe."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shoes = list(series)
    fig, axes = plt.subplots(1, len(shoes), figsize=(4 * len(shoes), 3.4), squeeze=False, sharey=True)
    for ax, shoe in zip(axes[0], shoes, strict=True):
        ax.plot(offsets, series[shoe]["first"], "o-", label="first shoe (sim)")
        ax.plot(offsets, series[shoe]["second"], "s-", label="second shoe (sim)")
        paper_first = paper.CONTACT_FIRST_SHOE_OF_10.get(shoe)
        if paper_first:
            ax.plot(offsets, [10 * v for v in paper_first], "k--", label="first shoe (paper)")
        ax.set_title(shoe)
        ax.set_xlabel("offset (mm)")
        ax.set_ylim(0, 105)
    return _save(fig, axes, "reoriented to side in box (%)", out)


def perception_markdown(result: dict[str, Any]) -> str:
    """`cell perception eval` metrics beside the paper's."""
    p = paper.PERCEPTION
    sp = result["state_precision"]

    def f(v: Any, digits: int = 4) -> str:
        return "n/a" if v is None else f"{v:.{digits}f}"

    rows = [("mean dimensionless keypoint error", f(result["keypoint_error"]), f(p["keypoint_error"]))]
    rows += [(f"state precision {s}", f(sp.get(s)), f(p["state_precision"][s])) for s in ("top", "side", "bottom")]
    rows += [("yaw error, top state (deg)", f(result["yaw_error_deg"], 2), f(p["yaw_error_deg"], 2)),
             ("roll error, top state (deg)", f(result["roll_error_deg"], 2), f(p["roll_error_deg"], 2)),
             ("KeypointNet fps per crop (ours: 2-core CPU; paper: RTX 3080)", f(result["fps"], 1), f(p["fps"], 0))]
    lines = ["| metric | ours (synthetic held-out) | paper (hardware images) |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    lines.append(f"\n{result.get('n_shoes', '?')} shoes from {result.get('data', '?')}.")
    return "\n".join(lines)
