"""KeypointNet shapes, the paper's loss on hand-made heat maps, heat-map decoding."""

import numpy as np
import pytest
import torch

from perception.detect import decode_heatmaps
from perception.loss import ALPHA, gaussian_targets, keypoint_loss, mse_loss, ned_loss, soft_argmax
from perception.network import KeypointNet, NetConfig, load_weights, save_weights


def test_heat_maps_have_the_input_size_and_five_channels() -> None:
    net = KeypointNet().eval()
    with torch.inference_mode():
        out = net(torch.zeros(2, 3, 128, 128))
    assert out.shape == (2, 5, 128, 128)
    convs = [m for m in net.encoder.modules() if isinstance(m, torch.nn.Conv2d)]
    deconvs = [m for m in list(net.decoder.modules()) + [net.head] if isinstance(m, torch.nn.ConvTranspose2d)]
    assert len(convs) == 5 and len(deconvs) == 5 and len(net.residual) == 5
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules()) >= 5 + 4 + 10
    assert isinstance(net.dropout, torch.nn.Dropout2d)


def test_other_input_sizes_keep_their_size() -> None:
    net = KeypointNet(NetConfig(input_size=96)).eval()
    with torch.inference_mode():
        assert net(torch.zeros(1, 3, 96, 96)).shape == (1, 5, 96, 96)


def test_weights_round_trip(tmp_path) -> None:
    net = KeypointNet().eval()
    save_weights(net, tmp_path / "w.pt")
    back = load_weights(tmp_path / "w.pt")
    x = torch.rand(1, 3, 128, 128) - 0.5
    with torch.inference_mode():
        assert torch.allclose(net(x), back(x), atol=0.05)
    with pytest.raises(FileNotFoundError):
        load_weights(tmp_path / "missing.pt")


def test_a_weights_file_that_is_not_one_is_refused_by_name(tmp_path) -> None:
    good = tmp_path / "w.pt"
    save_weights(KeypointNet().eval(), good)
    cases = {"garbage.pt": b"not torch", "empty.pt": b"", "cut.pt": good.read_bytes()[:1000]}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ValueError, match=f"{name}: not a readable KeypointNet weights file"):
            load_weights(tmp_path / name)
    torch.save({"format": "shoepack.keypointnet/1", "config": {"widths": [8, 16]}, "state_dict": {}},
               tmp_path / "shape.pt")
    with pytest.raises(ValueError, match=r"shape\.pt: the KeypointNet weights do not fit the network"):
        load_weights(tmp_path / "shape.pt")
    torch.save({"something": "else"}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match=r"foreign\.pt: not a shoepack KeypointNet weights file"):
        load_weights(tmp_path / "foreign.pt")


def _logits_from(targets: torch.Tensor) -> torch.Tensor:
    return targets.clone()  # the network's output is the heat map itself


def test_loss_is_low_on_the_truth_and_grows_with_displacement() -> None:
    kp = torch.tensor([[[20.0, 30.0], [100.0, 40.0], [64.0, 64.0], [30.0, 90.0], [90.0, 100.0]]])
    vis = torch.tensor([[True, True, True, False, True]])
    truth = gaussian_targets(kp, vis, 128)
    exact, parts = keypoint_loss(_logits_from(truth), kp, vis, fg_weight=0.0)
    shifted = gaussian_targets(kp + 6.0, vis, 128)
    worse, parts2 = keypoint_loss(_logits_from(shifted), kp, vis, fg_weight=0.0)
    assert parts["mse"] < 1e-6 < parts2["mse"]
    assert parts["ned"] < 0.01 < parts2["ned"]
    assert float(exact) < float(worse)
    # eq. 1 is the alpha-weighted sum of the two parts
    assert float(worse) == pytest.approx(ALPHA * parts2["mse"] + (1 - ALPHA) * parts2["ned"], rel=1e-5)


def test_ned_ignores_keypoints_labelled_hidden() -> None:
    kp = torch.tensor([[[20.0, 30.0], [100.0, 40.0]]])
    maps = gaussian_targets(kp, torch.tensor([[True, True]]), 64)
    logits = _logits_from(maps)
    moved = kp.clone()
    moved[0, 1] = torch.tensor([5.0, 5.0])  # the hidden point's label is far from its peak
    assert float(ned_loss(logits, moved, torch.tensor([[True, False]]))) < 0.01
    assert float(ned_loss(logits, moved, torch.tensor([[True, True]]))) > 0.2
    assert float(ned_loss(logits, moved, torch.tensor([[False, False]]))) == 0.0


def test_hand_made_ned_value() -> None:
    # one visible keypoint predicted 12 px right of its label on a 128 x 128 map -> 12 / 128
    logits = torch.zeros((1, 1, 128, 128))
    logits[0, 0, 50, 62] = 1.0
    kp = torch.tensor([[[50.0, 50.0]]])
    assert float(ned_loss(logits, kp, torch.tensor([[True]]))) == pytest.approx(12 / 128, abs=1e-4)
    assert torch.allclose(soft_argmax(logits)[0, 0], torch.tensor([62.0, 50.0]), atol=0.01)


def test_mse_is_the_pixel_mean_of_squared_errors() -> None:
    target = torch.zeros(1, 2, 4, 4)
    target[0, 0, 1, 1] = 1.0
    logits = torch.zeros((1, 2, 4, 4))  # heat 0 everywhere: one pixel off by 1 of 32
    assert float(mse_loss(logits, target, fg_weight=0.0)) == pytest.approx(1 / 32, rel=1e-4)


def test_decode_finds_sub_pixel_peaks_and_confidence() -> None:
    kp = torch.tensor([[[20.3, 30.0], [100.0, 40.6]]])
    maps = gaussian_targets(kp, torch.tensor([[True, False]]), 128)
    pts, conf = decode_heatmaps(_logits_from(maps).numpy())
    assert np.allclose(pts[0, 0], [20.3, 30.0], atol=0.25)
    assert conf[0, 0] > 0.99 and conf[0, 1] < 0.01
