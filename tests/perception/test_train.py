"""A short training run on a tiny synthetic set lowers the loss, writes weights and resumes."""

from pathlib import Path

import numpy as np
import pytest
import torch

from perception.evaluate import evaluate_synthetic
from perception.network import NetConfig, load_weights
from perception.synth import write_dataset
from perception.train import TrainConfig, train

pytestmark = pytest.mark.slow


def test_short_training_lowers_the_loss_and_resumes(tmp_path: Path) -> None:
    write_dataset(tmp_path / "data", 5, seed=3)
    cfg = TrainConfig(epochs=6, batch_size=4, seed=0, val_fraction=0.0, strong_augmentation=False,
                      net=NetConfig(widths=(8, 12, 16, 16, 16)))
    out = tmp_path / "w.pt"
    result = train(tmp_path / "data", out, cfg, progress=False, log=lambda _: None)
    losses = [h["loss"] for h in result["history"]]
    assert len(losses) == 6
    assert losses[-1] < 0.7 * losses[0]
    net = load_weights(out)
    (entry,) = net.extra["provenance"]["data"]  # the weights say what they learnt from
    assert entry["origin"] == {"generator": "synth", "first_seed": 3, "seeds": 1}
    with pytest.raises(ValueError, match=r"synth seed 3.*overlaps"):
        evaluate_synthetic(2, seed=3, weights=out)
    with torch.inference_mode():
        assert net(torch.zeros(1, 3, 128, 128)).shape == (1, 5, 128, 128)
    # resume continues from the checkpoint instead of starting over
    cfg2 = TrainConfig(**{**cfg.__dict__, "epochs": 7})
    resumed = train(tmp_path / "data", out, cfg2, resume=True, progress=False, log=lambda _: None)
    assert [h["epoch"] for h in resumed["history"]] == list(range(1, 8))
    assert np.isclose(resumed["history"][0]["loss"], losses[0])
