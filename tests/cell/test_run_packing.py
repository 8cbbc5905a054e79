"""Simulated tree tests: every combination x the four paper shoe types packs to a verified arrangement.

Each case runs the shoe type's tree on the in-process station (same world, physics and skills as
`cell run`, devices called directly, oracle perception, infinite time scale) on fixed seeds. A case
passes when every seed ends packed by the simulator's ground-truth checks (eqs. 6-9 and both shoes
inside the box) and, on every seed where no step had to be retried, the toppling count equals the
paper's (with the contact method, and with ``--no-contact``). High heels and leather shoes have no
stable bottom state, so their bottom combinations do not exist.

High heels in side+side-same need one shoe toppled from its side, the transition the paper's
primitive fails 9 times in 10 (the fingertip slides off the rounded edge and the shoe falls back;
docs/simulator.md). The high-heel tree file says ``side_topple: slender``, so topple_side commands the
slender rotation (onto the flat face, deeper, further; docs/skills.md), which the physics tips to the
top about 4 times in 5; the closed loop retries the fall-backs, so this cell packs like the others.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from cell.bench.suites import combos_for
from cell.commands.run import pack_pair
from cell.station import DirectStation
from trees.loader import load_tree

pytestmark = pytest.mark.slow

SHOES = ("sports", "high_heel", "leather", "sandal")
SEEDS = (0, 1, 2)
PAPER_TOPPLES = {
    True: {"top+top": 1, "top+side": 0, "top+bottom": 1, "side+side-same": 1, "side+side-io": 0, "side+bottom": 1,
           "bottom+bottom": 2},
    False: {"top+top": 2, "top+side": 1, "top+bottom": 2, "side+side-same": 2, "side+side-io": 0, "side+bottom": 1,
            "bottom+bottom": 2},
}
"""Toppling counts to placeable per combination (paper; docs/trees.md), with and without the contact method."""

CASES = [(shoe, combo, contact) for shoe in SHOES for combo in combos_for(shoe) for contact in (True, False)]


@pytest.fixture(scope="module")
def stations() -> Iterator[dict[str, DirectStation]]:
    made: dict[str, DirectStation] = {}
    yield made
    for station in made.values():
        station.close()


def _describe(summary: dict[str, Any]) -> str:
    steps = "; ".join(f"{s['skill']}={s['result']}" + (f" ({s['message']})" if s["result"] != "success" else "")
                      for s in summary["steps"])
    return (f"seed {summary['seed']}: success={summary['success']} failure={summary['failure']!r} "
            f"topples={summary['toppling_count']} retries={summary['retries']} steps: {steps}")


def test_the_matrix_covers_twenty_two_combinations_per_contact_mode() -> None:
    assert len(CASES) == 2 * (7 + 4 + 4 + 7)  # no bottom state: high_heel and leather have 4 combinations


@pytest.mark.parametrize(("shoe", "combo", "contact"), CASES,
                         ids=[f"{s}-{c}-{'contact' if k else 'no_contact'}" for s, c, k in CASES])
def test_pair_packs_with_the_papers_toppling_count(stations: dict[str, DirectStation], shoe: str, combo: str,
                                                   contact: bool) -> None:
    station = stations.get(shoe) or stations.setdefault(shoe, DirectStation.create(shoe, shoe))
    spec = load_tree(shoe, overrides=None if contact else {"use_contact": False})
    problems = []
    for seed in SEEDS:
        summary = pack_pair(station, spec, combo, seed)
        assert summary["combo"] == combo and summary["shoe"] == shoe
        checks = summary["final"]["checks"]
        if not (summary["success"] and checks["packed"]):
            problems.append("not packed: " + _describe(summary))
        elif summary["retries"] == 0 and summary["toppling_count"] != PAPER_TOPPLES[contact][combo]:
            problems.append(f"toppling count {summary['toppling_count']} != paper's {PAPER_TOPPLES[contact][combo]} "
                            "without retries: " + _describe(summary))
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("combo", ["top+bottom", "side+side-same"])
def test_the_zenoh_station_packs_exactly_as_the_in_process_shortcut(stations: dict[str, DirectStation],
                                                                    combo: str) -> None:
    """The product path (zenoh clients, sim control keys) gives the same pair as the direct devices."""
    from cell.station import ZenohStation

    spec = load_tree("sports")
    direct = stations.get("sports") or stations.setdefault("sports", DirectStation.create("sports", "sports"))
    expected = pack_pair(direct, spec, combo, 1)
    station = ZenohStation.embedded("sports", "sports", seed=1)
    try:
        got = pack_pair(station, spec, combo, 1)
    finally:
        station.close()
    assert got["success"] and got["final"]["checks"]["packed"], _describe(got)
    assert got["steps"] == expected["steps"] and got["toppling_count"] == expected["toppling_count"]
    for a, b in zip(got["final"]["shoes"], expected["final"]["shoes"], strict=True):
        assert a["position"] == pytest.approx(b["position"], abs=1e-9) and a["state"] == b["state"]
