"""Why a pair failed, as one cause per failed pair: the bench's table of progress, the HMI's failures by cause.

A pair's summary (cell/runtime/pairs.py) says how it ended in words: the tree's give-up reason, the
perception problems it met, the simulator's checks. :func:`failure_cause` reads them in a fixed order,
most specific first, and names one cause from :data:`CAUSES`; anything it does not recognise is
``other``, with the text kept as the example, so a new way of failing shows up instead of hiding.
It reads the summary's ``success`` and ``failure`` (what the production log keeps of a cycle too),
and on the bench its ``misreads`` (cell/bench/audit.py): perceptions that looked usable and were not,
against the simulator's truth. A pair that ended for a reason perception did not report (a goal
missed, a box state, a false confirmation) and had such a misread is put down to its first one,
``misread_<kind>``: that is where it went wrong, and the skills only carried it on.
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
    "perception_other": "perception unusable for another reason",
    "misread_count": "perception looked usable but counted the shoes wrong (bench: against the truth)",
    "misread_where": "a shoe read in the box that is not, or out of it (bench: against the truth)",
    "misread_state": "a shoe's state read wrong and acted on (bench: against the truth)",
    "misread_side": "a shoe's visible side read wrong and acted on (bench: against the truth)",
    "misread_pose": "a shoe's position or heading read off, toe and heel swapped included (bench: against the truth)",
    "misread_size": "a shoe's W or H read over 20 mm off (bench: against the truth)",
    "goal_missed": "a skill ran but did not achieve its goal within its retries",
    "planner_refused": "a planner refused every way to do the next step",
    "box_state": "a shoe in the box in a state no skill of the tree can change (it has no take_out)",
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
    misreads = summary.get("misreads") or []
    if misreads:
        return f"misread_{misreads[0]['kind']}"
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
        misreads = example.get("misreads") or []
        said = f"{example.get('failure')}"
        if cause.startswith("misread_"):
            said = f"perception {misreads[0]['perception']}: {misreads[0]['detail']}; then: {said}"
        row = {"cause": cause, "meaning": CAUSES[cause], "pairs": n, "share": n / total,
               "example": f"{example.get('shoe')} {example.get('combo')} seed {example.get('seed')}: {said}"}
        if example.get("frames"):
            row["frames"] = example["frames"]
            if example.get("frames_differ"):
                row["frames_differ"] = example["frames_differ"]
        rows.append(row)
    return rows


def cause_markdown(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "No pair failed."
    lines = ["| cause | pairs | share of failures | meaning | example |", "|---|---|---|---|---|"]
    for r in rows:
        example = str(r["example"]).replace("|", "/")
        if r.get("frames"):
            example += f" ([frames]({r['frames']}){'; ' + r['frames_differ'] if r.get('frames_differ') else ''})"
        lines.append(f"| {r['cause']} | {r['pairs']} | {100 * r['share']:.0f}% | {r['meaning']} | {example} |")
    return "\n".join(lines)
