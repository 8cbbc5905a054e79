"""The camera path packs: a floor on a fixed set of seeds that no bench default and no other test uses."""

import pytest

from cell.bench.suites import pack_trial, packing_specs
from cell.runtime.causes import failure_cause

FLOOR = 19
"""Of the 22 pairs (one per combination the paper reports, four types, seed 700): 21 packed when this
floor was set (the commit before the catalogue prior, the tracked belief and the footprint split
packed about two in three on unseen seeds, and 16 of these 22: the same pairs at 659d8e8)."""


@pytest.mark.slow
def test_the_camera_packs_a_fixed_set_of_unseen_pairs() -> None:
    specs = [s for s in packing_specs(1, 700, None, None, "keypointnet") if s["mode"] == "closed_loop"]
    assert len(specs) == 22
    results = [pack_trial(spec) for spec in specs]
    packed = sum(bool(r["success"]) for r in results)
    failures = [f"{r['shoe']} {r['combo']}: {failure_cause(r)}: {r['failure']}" for r in results if not r["success"]]
    assert packed >= FLOOR, "\n".join(failures)
