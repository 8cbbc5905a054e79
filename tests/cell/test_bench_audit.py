"""The bench's audit of camera perceptions against the truth, and the failed pairs recorded again."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cell.bench.audit import AuditedPerception, misread
from cell.bench.suites import packing_specs, record_failures
from domain.catalogue.loader import load_box, load_shoe
from domain.perceived import Perception
from domain.scene import ShoeState, VisibleSide
from hal.sim.world import CellWorld
from perception.oracle import oracle_perception


@pytest.fixture
def world() -> CellWorld:
    w = CellWorld(load_shoe("sports"), load_box("sports"), seed=2)
    w.reset("top+side", 2)
    return w


def test_a_perception_that_matches_the_truth_is_no_misread(world: CellWorld) -> None:
    truth = oracle_perception(world.snapshot())
    assert misread(truth, truth, 1) is None


@pytest.mark.parametrize(("change", "kind"), [
    (lambda s: replace(s, state=ShoeState.BOTTOM, visible_side=None), "state"),
    (lambda s: replace(s, position=s.position + np.array([0.04, 0.0, 0.0])), "pose"),
    (lambda s: replace(s, yaw=s.yaw + np.pi), "pose"),  # toe and heel swapped
    (lambda s: replace(s, height=s.height + 0.03), "size"),
])
def test_each_way_a_shoe_is_read_wrong(world: CellWorld, change, kind: str) -> None:
    truth = oracle_perception(world.snapshot())
    top = next(i for i, s in enumerate(truth.shoes) if s.state is ShoeState.TOP)
    shoes = list(truth.shoes)
    shoes[top] = change(shoes[top])
    found = misread(replace(truth, shoes=tuple(shoes)), truth, 3)
    assert found is not None and found.kind == kind and found.perception == 3


def test_side_where_and_count(world: CellWorld) -> None:
    truth = oracle_perception(world.snapshot())
    side = next(i for i, s in enumerate(truth.shoes) if s.state is ShoeState.SIDE)
    shoes = list(truth.shoes)
    other = VisibleSide.INSIDE if shoes[side].visible_side is VisibleSide.OUTSIDE else VisibleSide.OUTSIDE
    shoes[side] = replace(shoes[side], visible_side=other)
    assert misread(replace(truth, shoes=tuple(shoes)), truth, 1).kind == "side"  # type: ignore[union-attr]
    moved = replace(truth, shoes=truth.shoes[1:], shoes_in_box=truth.shoes[:1])
    assert misread(moved, truth, 1).kind == "where"  # type: ignore[union-attr]
    assert misread(replace(truth, shoes=truth.shoes[:1]), truth, 1).kind == "count"  # type: ignore[union-attr]


class _Script:
    """A perception source that answers what it is given, in order."""

    def __init__(self, *answers: Perception) -> None:
        self.answers = list(answers)
        self.expected: list[object] = []

    def perceive(self) -> Perception:
        return self.answers.pop(0)

    def expect_pair(self, prior: object) -> None:
        self.expected.append(prior)


def test_only_usable_perceptions_are_audited_and_a_pair_starts_afresh(world: CellWorld) -> None:
    truth = oracle_perception(world.snapshot())
    wrong = replace(truth, shoes=tuple(replace(s, yaw=s.yaw + np.pi) for s in truth.shoes))
    unusable = replace(wrong, problems=("box not found",))
    audit = AuditedPerception(_Script(unusable, wrong, truth, wrong), world)  # type: ignore[arg-type]
    for _ in range(3):
        audit.perceive()
    assert [(m.perception, m.kind) for m in audit.misreads] == [(2, "pose")]  # the unusable one told the tree
    audit.expect_pair(None)
    assert audit.misreads == [] and audit.source.expected == [None]  # type: ignore[attr-defined]
    audit.perceive()
    assert [m.perception for m in audit.misreads] == [1]


@pytest.mark.slow
def test_a_failed_pair_is_recorded_again_with_the_frame_where_it_went_wrong(tmp_path: Path) -> None:
    spec = packing_specs(1, 1, ("sports",), ("side+side-io",), "keypointnet")[0]
    # a pair that packs, entered as failed with a misread at its second perception: the re-run records
    # its frames, points at the second one, and says that it ended otherwise
    result = {"success": False, "failure": "made up", "misreads": [{"perception": 2, "kind": "side", "detail": "x"}]}
    records = [{"spec": spec, "result": result}]
    assert record_failures(records, tmp_path / "failed") == 1
    assert result["frames"] == "failed/sports-side+side-io-seed1/pair-000/perceive-02.png"
    assert (tmp_path / result["frames"]).is_file()
    assert "ended otherwise" in str(result["frames_differ"])
    assert record_failures(records, tmp_path / "failed") == 0  # already recorded: reused
