"""Why a pair failed, as one cause per failed pair: the bench's table of progress, the HMI's failures by cause.

A pair's summary (cell/runtime/pairs.py) says how it ended in words: the tree's give-up reason, the
perception problems it met, the simulator's checks. :func:`failure_cause` reads them in a fixed order,
most specific first, and names one cause from :data:`CAUSES`; anything it does not recognise is
``other``, with the text kept as the example, so a new way of failing shows up instead of hiding.
It reads only the summary's ``success`` and ``failure`` (what the production log keeps of a cycle too):
no ground truth beyond the simulator's end-of-pair checks.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

CAUSES: dict[str, str] = {
    "detection": "shoes merged or missed by detection (a count other than two)",
    "keypoints": "toe or heel not found on a detected shoe",
    "box_not_found": "the box was not found",
    "out_of_view": "a shoe partly out of the camera's view",
    "above_rim": "a shoe in the box read above its rim",
    "perception_other": "perception unusable for another reason",
    "goal_missed": "a skill ran but did not achieve its goal within its retries",
    "planner_refused": "a planner refused every way to do the next step",
    "box_state": "a shoe in the box in a state no skill can change",
    "no_step": "no step applies to what was perceived",
    "budget": "the pair's retry or step budget ran out",
    "confirmed_wrongly": "the tree confirmed a packed pair the simulator's checks reject",
    "timeout": "the pair ran out of time",
    "interrupted": "an operator or a fault interrupted the pair",
    "other": "anything else (the example says what)",
}


def failure_cause(summary: dict[str, Any]) -> str | None:
    """The cause of a failed pair (a key of CAUSES), or None for a packed one."""
    if summary.get("success"):
        return None
    failure = str(summary.get("failure") or "")
    text = failure.lower()
    if text.startswith("interrupted"):
        return "interrupted"
    if "took longer than" in text:
        return "timeout"
    if "simulator's checks fail" in text:
        return "confirmed_wrongly"
    if text.startswith("perception failed") or text.startswith("expected a pair of shoes"):
        return _perception_cause(failure)
    if "did not achieve its goal" in text:
        return "goal_missed"
    if "cannot be reoriented" in text or "needs a hand" in text:
        return "box_state"
    if "refused" in text or "planning" in text:
        return "planner_refused"
    if "no step applies" in text:
        return "no_step"
    if "retries exceed" in text or "steps without packing" in text:
        return "budget"
    return "other"


def _perception_cause(text: str) -> str:
    """The cause of the last unusable perception (its problems are in the give-up text), most basic first."""
    text = text.lower()
    if "no shoe found" in text or ("found " in text and ", expected " in text) or "expected a pair" in text:
        return "detection"
    if "box not found" in text or "box is partly out of view" in text or "box contour unusable" in text:
        return "box_not_found"
    if "toe or heel not found" in text:
        return "keypoints"
    if "above the rim" in text:
        return "above_rim"
    if "partly out of view" in text:
        return "out_of_view"
    return "perception_other"


def cause_table(summaries: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Failed pairs by cause, most frequent first: cause, meaning, count, share of failures, one example."""
    failed = [(failure_cause(s), s) for s in summaries if not s.get("success")]
    counts = Counter(cause for cause, _ in failed)
    total = sum(counts.values())
    rows = []
    for cause, n in counts.most_common():
        assert cause is not None
        example = next(s for c, s in failed if c == cause)
        rows.append({"cause": cause, "meaning": CAUSES[cause], "pairs": n, "share": n / total,
                     "example": f"{example.get('shoe')} {example.get('combo')} seed {example.get('seed')}: "
                                f"{example.get('failure')}"})
    return rows


def cause_markdown(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "No pair failed."
    lines = ["| cause | pairs | share of failures | meaning | example |", "|---|---|---|---|---|"]
    for r in rows:
        example = str(r["example"]).replace("|", "/")
        lines.append(f"| {r['cause']} | {r['pairs']} | {100 * r['share']:.0f}% | {r['meaning']} | {example} |")
    return "\n".join(lines)
