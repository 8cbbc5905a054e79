"""Calibration of the section simulator against the paper's reorientation experiments.

The paper (Dong et al., its tables shipped in domain/paper_tables.json) measured, on hardware,
how often each toppling primitive reached its target state (10 trials per shoe type and transition)
and how often a contact release over the box edge tipped a top-state shoe onto its side with Z away
from the wall, per release offset, as first and as second shoe. This module re-runs those
experiments here in the section physics (:mod:`hal.sim.section`) on the section-plane paths of
:mod:`cell.bench.experiments` (built from the planners' own geometry and motion parameters; the
planned paths match them, tests/cell/bench), with the catalogue's randomised physical parameters and
a placement error drawn from the shoe file's ``placement_error_mm``, and compares. It is the library
behind ``scripts/calibrate_sim.py`` and ``cell bench reorient``.

Every cell draws from its own generator, seeded by ``(seed, crc32(cell key))``: a cell's rate
depends only on the seed and its own physics, not on which other cells ran before it.

The paper's figures come from :mod:`domain.paper` (the one shipped copy of its tables).
"""

from __future__ import annotations

import zlib
from typing import TypedDict

import numpy as np

from cell.bench import experiments as ex
from domain import paper
from domain.catalogue import load_box, load_shoe, paper_shoes
from domain.scene import ShoeState
from hal.sim import section as sec
from skills.params import SIDE_TOPPLE, ToppleParams

TOPPLES: dict[str, tuple[ShoeState, ShoeState]] = {
    "bottom2side": (ShoeState.BOTTOM, ShoeState.SIDE),
    "side2top": (ShoeState.SIDE, ShoeState.TOP),
    "top2side": (ShoeState.TOP, ShoeState.SIDE),
}
"""Toppling transitions of the paper: name -> (from state, target state)."""

PAPER_SHOES: tuple[str, ...] = paper_shoes()
PAPER_TOPPLING_OF_10: dict[str, dict[str, int | None]] = paper.table("toppling_success_of_10")
"""The paper's toppling_success_of_10 (None: the shoe has no stable bottom state)."""
_CONTACT_FIRST = paper.table("contact_reorientation_first_shoe_of_10")
PAPER_CONTACT_OFFSETS_MM: tuple[int, ...] = tuple(_CONTACT_FIRST["offsets_mm"])
PAPER_CONTACT_FIRST_OF_10: dict[str, tuple[int, ...]] = {shoe: tuple(_CONTACT_FIRST[shoe]) for shoe in PAPER_SHOES}
"""The paper's contact_reorientation_first_shoe_of_10, per offset of PAPER_CONTACT_OFFSETS_MM."""
PAPER_CONTACT_FIRST_TOTAL_PERCENT: dict[str, float] = _CONTACT_FIRST["total_percent"]
PAPER_CONTACT_SECOND_TOTAL_PERCENT: dict[str, float | str] = paper.table("contact_reorientation_second_shoe_total_percent")
"""The paper's contact_reorientation_second_shoe_total_percent (text where only a figure has it)."""


class CalibrationRow(TypedDict):
    """One line of the table. ``kind``: toppling | toppling_skills (unscored: the rotation the planner commands
    where it is not the paper's) | contact_first | contact_first_total | contact_second_total;
    ``cell``: the transition (toppling), the offset in mm (contact_first) or "total"; ``sim`` and
    ``paper`` in percent (``sim`` None where the shoe has no such state, ``paper`` None where the paper
    gives no number); ``scored``: counted in :func:`mean_abs_gap` (totals of cells already scored are
    not); ``note``: the paper's words where it has no number."""

    kind: str
    shoe: str
    cell: str
    sim: float | None
    paper: float | None
    scored: bool
    note: str


def _rng(seed: int, key: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(key.encode())])


PATHS = ("planned", "section")
"""Where a toppling trial's finger path comes from: the real planner's plan (planned, the default) or
the section-plane generator built from the same parameters (section); cell.bench.experiments."""


def toppling_rate(shoe: str, transition: str, trials: int, seed: int,
                  side: ToppleParams = SIDE_TOPPLE, paths: str = "planned") -> float:
    """Fraction of ``trials`` in which the nominal primitive for ``transition`` (bottom2side, side2top,
    top2side) reached the target state, with sampled physical parameters and placement error.

    ``shoe`` is a catalogue name or a path; ``side``: the side -> top rotation (default the paper's;
    :func:`cell.bench.experiments.commanded_side_rotation` gives the one the planner commands for the shoe).
    ``paths``: ``planned`` drives the physics with the planner's own plan (planned once per cell,
    then shifted by each trial's placement error), ``section`` with the section-plane generator.
    Raises ValueError for an unknown transition or paths, or trials < 1.
    """
    if paths not in PATHS:
        raise ValueError(f"unknown paths {paths!r}; expected one of {', '.join(PATHS)}")
    if transition not in TOPPLES:
        raise ValueError(f"unknown transition {transition!r}; expected one of {sorted(TOPPLES)}")
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    model = load_shoe(shoe)
    src, dst = TOPPLES[transition]
    key = f"toppling/{model.name}/{transition}"
    if side != SIDE_TOPPLE:
        key += f"/{side.contact_inset:g},{side.press_depth:g},{side.overshoot:g}"
    rng = _rng(seed, key)
    ok = 0
    for _ in range(trials):
        params = sec.sample_params(model, rng)
        offset = float(rng.normal(0.0, model.placement_error))
        if paths == "planned":
            result = ex.planned_topple_episode(model, src, params, offset=offset, side=side)
        else:
            result = ex.topple(model, src, params, direction=1, offset=offset, side=side)
        ok += result.state is dst
    return ok / trials


def contact_rate(shoe: str, offset_mm: float, second: bool, trials: int, seed: int) -> float:
    """Fraction of ``trials`` in which a contact release ``offset_mm`` inside wall C (plus placement
    error) ended in the box on its side with Z towards wall B; ``second``: a first shoe lies in the box.

    ``shoe`` is a catalogue name or a path; its ``default_box`` is used. Raises ValueError for trials < 1.
    """
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    model = load_shoe(shoe)
    box = load_box(model.default_box)
    cut = sec.BoxSection.of(box)
    rng = _rng(seed, f"contact/{model.name}/{offset_mm:g}/{'second' if second else 'first'}")
    ok = 0
    for _ in range(trials):
        params = sec.sample_params(model, rng, box)
        offset = offset_mm / 1000.0 + float(rng.normal(0.0, model.placement_error))
        ok += ex.drop_succeeded(ex.drop(model, cut, offset, params, second=second))
    return ok / trials


def _row(kind: str, shoe: str, cell: str, sim: float | None, paper: float | None, scored: bool,
         note: str = "") -> CalibrationRow:
    return CalibrationRow(kind=kind, shoe=shoe, cell=cell, sim=sim, paper=paper, scored=scored, note=note)


def calibration_table(trials: int, seed: int, shoes: tuple[str, ...] = PAPER_SHOES,
                      paths: str = "planned") -> list[CalibrationRow]:
    """Every experiment of the paper for ``shoes`` (names or file paths; default: the paper's four),
    sim next to paper. A type the paper did not test gets rows with ``paper`` None, unscored.
    ``paths``: where the toppling trials' finger paths come from (:data:`PATHS`, :func:`toppling_rate`);
    the contact drops always start from the planner's release pose built in the section plane."""
    models = [load_shoe(shoe) for shoe in shoes]
    rows: list[CalibrationRow] = []
    for model in models:
        name = model.name  # the paper's figures are looked up by type name, also for a file path
        for transition, count in PAPER_TOPPLING_OF_10.get(name, dict.fromkeys(TOPPLES)).items():
            if TOPPLES[transition][0] is ShoeState.BOTTOM and not model.has_state("bottom"):
                rows.append(_row("toppling", name, transition, None, None if count is None else 10.0 * count,
                                 False, "no stable bottom state in the shoe file"))
                continue
            sim = 100.0 * toppling_rate(model.file, transition, trials, seed, paths=paths)
            rows.append(_row("toppling", name, transition, sim, None if count is None else 10.0 * count,
                             count is not None))
            commanded = ex.commanded_side_rotation(model)
            if transition == "side2top" and commanded != SIDE_TOPPLE:
                rate = 100.0 * toppling_rate(model.file, transition, trials, seed, side=commanded, paths=paths)
                rows.append(_row("toppling_skills", name, transition, rate, None, False,
                                 "the slender rotation the planner commands instead of the paper's"))
    for model in models:
        name = model.name
        counts = PAPER_CONTACT_FIRST_OF_10.get(name)
        firsts, seconds = [], []
        for k, offset in enumerate(PAPER_CONTACT_OFFSETS_MM):
            sim = 100.0 * contact_rate(model.file, offset, False, trials, seed)
            firsts.append(sim)
            paper = None if counts is None else 10.0 * counts[k]
            rows.append(_row("contact_first", name, str(offset), sim, paper, paper is not None))
            seconds.append(100.0 * contact_rate(model.file, offset, True, trials, seed))
        total = PAPER_CONTACT_FIRST_TOTAL_PERCENT.get(name)
        rows.append(_row("contact_first_total", name, "total", float(np.mean(firsts)), total, False))
        ref = PAPER_CONTACT_SECOND_TOTAL_PERCENT.get(name)
        number = float(ref) if isinstance(ref, (int, float)) else None
        rows.append(_row("contact_second_total", name, "total", float(np.mean(seconds)), number,
                         number is not None, ref if isinstance(ref, str) else ""))
    return rows


def mean_abs_gap(rows: list[CalibrationRow]) -> float:
    """Mean |sim - paper| in percentage points over the scored rows. Raises ValueError if none is scored."""
    gaps = [abs(r["sim"] - r["paper"]) for r in rows
            if r["scored"] and r["sim"] is not None and r["paper"] is not None]
    if not gaps:
        raise ValueError("no scored rows (sim and paper both present) to average")
    return float(np.mean(gaps))


def format_table(rows: list[CalibrationRow]) -> str:
    """The table as text, one cell a line: sim %, paper %, gap."""
    lines = [f"{'cell':38s} {'sim %':>6s} {'paper %':>8s} {'gap':>6s}"]
    for r in rows:
        label = {"toppling": f"{r['shoe']} {r['cell']}",
                 "toppling_skills": f"{r['shoe']} {r['cell']} (skills/)",
                 "contact_first": f"{r['shoe']} contact first {r['cell']} mm",
                 "contact_first_total": f"{r['shoe']} contact first total",
                 "contact_second_total": f"{r['shoe']} contact second total"}[r["kind"]]
        sim = "n/a" if r["sim"] is None else f"{r['sim']:.0f}"
        paper = "n/a" if r["paper"] is None else f"{r['paper']:.0f}"
        if r["paper"] is None and r["note"] and r["sim"] is not None and r["kind"] == "contact_second_total":
            paper = "(fig.)"
        gap = "      "
        if r["scored"] and r["sim"] is not None and r["paper"] is not None:
            gap = f"{r['sim'] - r['paper']:+6.0f}"
        note = f"   {r['note']}" if r["note"] else ""
        lines.append(f"{label:38s} {sim:>6s} {paper:>8s} {gap}{note}")
    return "\n".join(lines)
