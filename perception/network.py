"""KeypointNet: the encoder-decoder heat-map network of the paper, sized for a 2-core CPU.

Encoder: five 3x3 convolutions (strides 2, 2, 2, 2, 1: 128 -> 8 pixels), five basic residual blocks
at the bottleneck, decoder: four 4x4 transposed convolutions (stride 2, back to the input size) and a
3x3 transposed convolution as the output layer, with dropout before it. Batch norm follows every
hidden layer; the output layer gives one heat map per keypoint, ~1 at a visible keypoint and ~0
elsewhere (its peak is the confidence). Channel widths are chosen so a 128x128 crop runs at well
over 36 fps on this CPU (see scripts/bench_perception.py); the paper's network ran at 36 fps on an
RTX 3080.

Two additions the paper does not describe, both cheap and both switchable in :class:`NetConfig`:
CoordConv input channels (pixel x, y) and additive skips from each encoder map to the decoder map of
the same size. Without them the network sat at "predict the crop centre" for the whole CPU budget
(hundreds of steps with no progress in the NED term); the layer counts stay the paper's.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from domain.perceived import KEYPOINT_NAMES
from perception.crop import CROP_SIZE


@dataclass(frozen=True)
class NetConfig:
    """Architecture settings stored with the weights."""

    widths: tuple[int, ...] = (24, 32, 48, 64, 96)
    strides: tuple[int, ...] = (2, 2, 2, 2, 1)
    coord_channels: bool = True
    skips: bool = True
    n_keypoints: int = len(KEYPOINT_NAMES)
    dropout: float = 0.1
    input_size: int = CROP_SIZE


def _conv_bn(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True))


class ResidualBlock(nn.Module):
    """Basic residual block (two 3x3 conv + BN, identity shortcut) as in ResNet-18/34."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.Conv2d(channels, channels, 3, 1, 1, bias=False), nn.BatchNorm2d(channels),
                                  nn.ReLU(inplace=True), nn.Conv2d(channels, channels, 3, 1, 1, bias=False),
                                  nn.BatchNorm2d(channels))
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(x + self.body(x))


class KeypointNet(nn.Module):
    """RGB crop (B x 3 x S x S, values in [-0.5, 0.5]) -> keypoint logits (B x 5 x S x S)."""

    def __init__(self, config: NetConfig | None = None) -> None:
        super().__init__()
        self.config = config or NetConfig()
        self.extra: dict[str, Any] = {}  # metadata stored with the weights (history, threshold)
        w = self.config.widths
        if len(w) != 5:
            raise ValueError(f"widths: KeypointNet has five encoder layers, got {len(w)} widths")
        strides = self.config.strides
        if len(strides) != 5:
            raise ValueError(f"strides: KeypointNet has five encoder layers, got {len(strides)} strides")
        enc: list[nn.Module] = []
        cin = 5 if self.config.coord_channels else 3
        for cout, s in zip(w, strides, strict=True):
            enc.append(_conv_bn(cin, cout, s))
            cin = cout
        self.encoder = nn.Sequential(*enc)
        self.residual = nn.Sequential(*[ResidualBlock(w[-1]) for _ in range(5)])
        dec: list[nn.Module] = []
        # four hidden transposed convolutions undo the encoder's strides, the fifth is the output layer
        ups = [s for s in strides if s == 2]
        ups = ups + [1] * (4 - len(ups))
        # with skips the decoder widths match the encoder maps of the same size, so they can be added
        dec_widths = (w[2], w[1], w[0], w[0]) if self.config.skips else (w[3], w[2], w[1], w[0])
        for cout, s in zip(dec_widths, ups, strict=True):
            if s == 2:
                dec += [nn.ConvTranspose2d(cin, cout, 4, 2, 1, bias=False)]
            else:
                dec += [nn.ConvTranspose2d(cin, cout, 3, 1, 1, bias=False)]
            dec += [nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
            cin = cout
        self.decoder = nn.Sequential(*dec)
        self.dropout = nn.Dropout2d(self.config.dropout)
        self.head = nn.ConvTranspose2d(cin, self.config.n_keypoints, 3, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.config.coord_channels:  # CoordConv: pixel position as two extra input channels
            b, _, h, w = x.shape
            ys = torch.linspace(-0.5, 0.5, h, dtype=x.dtype, device=x.device).view(1, 1, h, 1).expand(b, 1, h, w)
            xs = torch.linspace(-0.5, 0.5, w, dtype=x.dtype, device=x.device).view(1, 1, 1, w).expand(b, 1, h, w)
            x = torch.cat([x, xs, ys], dim=1)
        if not self.config.skips:
            return self.head(self.dropout(self.decoder(self.residual(self.encoder(x)))))
        feats = []
        for layer in self.encoder:
            x = layer(x)
            feats.append(x)
        x = self.residual(x)
        # additive skips: each decoder layer's output gets the encoder feature map of the same size
        for i in range(4):
            x = self.decoder[3 * i:3 * i + 3](x)
            for f in feats[:-1]:
                if f.shape == x.shape:
                    x = x + f
                    break
        return self.head(self.dropout(x))


def save_weights(model: KeypointNet, path: str | Path, extra: dict[str, Any] | None = None) -> None:
    """Weights + config (+ training metadata) in one small torch file (half-precision tensors)."""
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    torch.save({"format": "shoepack.keypointnet/1", "config": asdict(model.config), "state_dict": state,
                "extra": extra or {}}, Path(path))


def load_weights(path: str | Path) -> KeypointNet:
    """A KeypointNet in eval mode from :func:`save_weights` output; raises ValueError on a foreign file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no KeypointNet weights file")
    blob = _read_blob(path)
    try:
        cfg = dict(blob["config"])
        cfg["widths"] = tuple(cfg["widths"])
        cfg["strides"] = tuple(cfg.get("strides", (2, 2, 2, 2, 1)))
        model = KeypointNet(NetConfig(**cfg))
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in blob["state_dict"].items()})
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:  # a config or tensors that do not fit
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path}: the KeypointNet weights do not fit the network they describe: {first}") from None
    model.eval()
    model.extra = dict(blob.get("extra") or {})
    return model


def _read_blob(path: Path) -> dict[str, Any]:
    """The weights file's dictionary (tensors and plain data only, never code); ValueError naming the file."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        text = str(exc).strip()
        first = text.splitlines()[0].split(". ")[0].rstrip(".") if text else type(exc).__name__
        raise ValueError(f"{path}: not a readable KeypointNet weights file (empty, cut short or another "
                         f"format: {first})") from None
    if not isinstance(blob, dict) or blob.get("format") != "shoepack.keypointnet/1":
        raise ValueError(f"{path}: not a shoepack KeypointNet weights file")
    return blob


def update_weights_extra(path: str | Path, **values: Any) -> None:
    """Add metadata (e.g. the calibrated visibility threshold) to a weights file in place."""
    path = Path(path)
    blob = _read_blob(path)
    blob["extra"] = {**(blob.get("extra") or {}), **values}
    torch.save(blob, path)
