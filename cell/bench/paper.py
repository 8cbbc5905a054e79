"""The paper's figures the benchmark compares against, in the shapes its report reads.

Read from the package's one copy of the paper's tables (:mod:`domain.paper`).
"""

from __future__ import annotations

from typing import Any

from domain.paper import table

_PACKING = table("packing_success_of_10")
_COUNTS = table("toppling_counts_to_placeable")
_COMBOS: tuple[str, ...] = tuple(_COUNTS["combinations"])
PACKING_COLUMNS: tuple[str, ...] = tuple(_PACKING["columns"])

PACKING_SUCCESS_OF_10: dict[str, tuple[int | None, ...]] = {
    combo: tuple(row) for combo, row in _PACKING.items() if combo in _COMBOS}
"""The paper's Table of packing success per combination (its row order), one count per PACKING_COLUMNS shoe."""

TOPPLING_COUNTS: dict[str, dict[str, int]] = {
    ours: dict(zip(_COMBOS, _COUNTS[theirs], strict=True))
    for ours, theirs in (("with_contact", "with_contact_method"), ("without_contact", "without_contact_method"))}

TOPPLING_SUCCESS_OF_10: dict[str, dict[str, int | None]] = table("toppling_success_of_10")

_CONTACT_FIRST = table("contact_reorientation_first_shoe_of_10")
CONTACT_OFFSETS_MM: tuple[int, ...] = tuple(_CONTACT_FIRST["offsets_mm"])
CONTACT_FIRST_SHOE_OF_10: dict[str, tuple[int, ...]] = {shoe: tuple(_CONTACT_FIRST[shoe]) for shoe in PACKING_COLUMNS}
CONTACT_SECOND_SHOE_PERCENT: dict[str, float | None] = {
    shoe: float(value) if isinstance(value, (int, float)) else None
    for shoe, value in table("contact_reorientation_second_shoe_total_percent").items()}
"""None where the paper gives the figure only in a plot."""

_PERCEPTION = table("perception")
PERCEPTION: dict[str, Any] = {
    "keypoint_error": _PERCEPTION["keypoint_mean_dimensionless_error"],
    "state_precision": {k: v for k, v in _PERCEPTION["state_precision"]["KeypointNet"].items() if k != "weighted"},
    "yaw_error_deg": _PERCEPTION["orientation_top_state_deg"]["KeypointNet"]["yaw"],
    "roll_error_deg": _PERCEPTION["orientation_top_state_deg"]["KeypointNet"]["roll"],
    "fps": float(_PERCEPTION["fps"]["KeypointNet_model_rtx3080"])}


def paper_packing_rate(combo: str, shoe: str) -> float | None:
    """The paper's packing success (0..1) for a combination and shoe type, None where N/A."""
    row = PACKING_SUCCESS_OF_10.get(combo)
    if row is None or shoe not in PACKING_COLUMNS:
        return None
    value = row[PACKING_COLUMNS.index(shoe)]
    return None if value is None else value / 10.0
