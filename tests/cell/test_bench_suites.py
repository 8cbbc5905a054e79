"""Bench trials run the product's station and trees; with KeypointNet the trees see camera frames."""

from __future__ import annotations

import pytest

from cell.bench.suites import pack_trial, packing_specs
from cell.station import DirectStation


def test_the_in_process_station_can_perceive_through_the_camera_and_keypointnet() -> None:
    station = DirectStation.create("sports", "sports", seed=3, perception="keypointnet")
    try:
        station.control.reset("side+side-io", seed=3)
        result = station.perception.perceive()
    finally:
        station.close()
    assert "perception keypointnet" in station.description
    assert result.ok, result.problems
    assert len(result.shoes) == 2 and result.box is not None
    assert result.timings_ms["total_ms"] > 0  # the pipeline ran on a frame (the oracle has no timings)


def test_an_unknown_perception_mode_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="perception mode 'sonar'"):
        DirectStation.create("sports", "sports", perception="sonar")


def test_packing_specs_carry_the_perception_and_a_keypointnet_trial_reports_a_pair() -> None:
    specs = packing_specs(1, 3, ("sports",), ("side+side-io",), "keypointnet")
    assert {s["perception"] for s in specs} == {"keypointnet"} and len(specs) == 2  # closed and open loop
    summary = pack_trial(specs[0])
    assert summary["combo"] == "side+side-io" and "final" not in summary  # outcomes, not world dumps
    assert summary["success"] is True and summary["failure"] is None  # this pair packs through the camera
    assert [s["skill"] for s in summary["steps"]] == ["place_first", "place_second"]
