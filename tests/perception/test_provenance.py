"""Data origins: recorded by the renderer's datasets, compared by seed, refused where they overlap."""

from pathlib import Path

import pytest

from perception.network import load_weights
from perception.pipeline import SHIPPED_WEIGHTS
from perception.provenance import DataOrigin, check_unseen, dataset_origin, seen_origins
from perception.synth import write_dataset


def test_origins_overlap_only_with_the_same_generator_and_a_seed_in_common() -> None:
    train = DataOrigin("packing", 100_000, 600)
    assert train.overlaps(DataOrigin("packing", 100_599, 5)) and train.overlaps(DataOrigin("packing", 99_999, 2))
    assert not train.overlaps(DataOrigin("packing", 100_600, 100))
    assert not train.overlaps(DataOrigin("synth", 100_000))  # other scenes with the same number
    assert train.describe() == "packing seed 100000-100599" and DataOrigin("synth", 7).describe() == "synth seed 7"
    with pytest.raises(ValueError, match="generator 'photos'"):
        DataOrigin("photos", 1)


def test_a_synthetic_dataset_records_its_origin(tmp_path: Path) -> None:
    write_dataset(tmp_path, 2, seed=41)
    assert dataset_origin(tmp_path) == DataOrigin("synth", 41)
    assert dataset_origin(tmp_path / "nowhere") is None


def test_the_shipped_weights_say_what_trained_and_calibrated_them_and_refuse_those_seeds() -> None:
    extra = load_weights(SHIPPED_WEIGHTS).extra
    seen = {folder: origin for folder, origin in seen_origins(extra)}
    assert seen["data/synth3_train"] == DataOrigin("synth", 21) and seen["data/synth3_val"] == DataOrigin("synth", 22)
    assert seen["data/pack_train"] == DataOrigin("packing", 100_000, 600)
    with pytest.raises(ValueError, match="overlaps data/pack_val"):
        check_unseen(extra, DataOrigin("packing", 200_050, 10), "a packing set")
    check_unseen(extra, DataOrigin("synth", 7), "the default evaluation")  # unseen: no error
