"""A pair tells the camera's perceiver what it packs, through every wrapper a run may put around it."""

import pytest

from cell.runtime.observers import Observers
from cell.runtime.pairs import pack_pair
from cell.station import DirectStation
from cell.tools.observing import attach_observers
from cell.tools.record import Recorder
from domain.scene import default_camera_pose
from perception.pipeline import Perceiver
from trees.loader import load_tree


@pytest.mark.slow
@pytest.mark.parametrize("recorded", [False, True])
def test_the_perceiver_knows_the_pairs_type_recorded_or_not(tmp_path, recorded: bool) -> None:
    station = DirectStation.create("sports", "sports", seed=1, perception="keypointnet")
    perceiver = station.perception.perceiver  # type: ignore[attr-defined]
    assert isinstance(perceiver, Perceiver) and perceiver.prior is None and perceiver.footprints is None
    if recorded:
        attach_observers(station, Observers([Recorder(tmp_path)]), default_camera_pose(), {})
    try:
        summary = pack_pair(station, load_tree("sports"), "side+side-io", 1, quiet=True)
    finally:
        station.close()
    assert perceiver.prior is not None and perceiver.prior.shoe_type == "sports"
    assert perceiver.footprints is not None
    assert summary["steps"], summary
    if recorded:
        assert sorted(p.name for p in tmp_path.rglob("perceive-*.png"))


def test_a_type_added_as_data_is_found_beside_its_tree_file() -> None:
    from dataclasses import replace

    from cell.runtime.pairs import shoe_file_for

    boot = load_tree("docs/examples/ankle_boot/ankle_boot_tree.yaml")
    model = shoe_file_for(boot)
    assert model is not None and model.name == "ankle_boot" and model.stable_states  # not in the catalogue
    assert shoe_file_for(load_tree("sports")).name == "sports"  # type: ignore[union-attr]
    assert shoe_file_for(replace(boot, shoe_type="no_such_type")) is None  # perceived without a prior
