"""Training of KeypointNet on a COCO keypoints folder, with checkpoints and resume.

Adam at 1e-3, stepped down to 1e-4 for the last part of training (the paper: epoch 290 of 340;
here ``lr_drop`` of the epochs, 0.85 by default). A checkpoint (model, optimiser, epoch, history)
is written after every epoch next to the output, so an interrupted run continues with
``resume=True``; the output file holds only the half-precision weights and the config.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from tqdm import tqdm

from hal.messages import RgbdFrame
from perception.augment import BaseCrop, augment, make_base_crop
from perception.crop import CROP_SIZE
from perception.dataset import CocoDataset, KeypointSample, load_coco
from perception.deproject import HeightMapper
from perception.detect import DepthDetector, masks_for_labels
from perception.loss import ALPHA, SIGMA_PX, keypoint_loss
from perception.network import KeypointNet, NetConfig, load_weights, save_weights
from perception.provenance import dataset_origin, weights_provenance


def to_tensor(crops: NDArray[np.uint8]) -> torch.Tensor:
    """B x S x S x 3 uint8 RGB -> B x 3 x S x S float in [-0.5, 0.5] (the network's input)."""
    return torch.from_numpy(np.ascontiguousarray(crops.transpose(0, 3, 1, 2))).float().div_(255.0).sub_(0.5)


def load_base_crops(dataset: CocoDataset, limit: int | None = None, progress: bool = False) -> list[BaseCrop]:
    """Cut every labelled shoe out of its frame once (colour, detection mask, keypoints)."""
    samples = dataset.samples[:limit] if limit else dataset.samples
    mapper = height_mapper(dataset)
    crops: list[BaseCrop] = []
    for group in tqdm(by_image(samples), desc="load", unit="frame", disable=not progress):
        color, _, masks = read_labelled_frame(group, dataset, mapper)
        crops += [make_base_crop(color, mask, s.keypoints, s.visible, s.bbox) for s, mask in zip(group, masks,
                                                                                                 strict=True)]
    return crops


def height_mapper(dataset: CocoDataset) -> HeightMapper | None:
    """Depth -> heights above the table for a dataset that recorded its camera, else None."""
    if dataset.intrinsics is None or dataset.world_T_camera is None:
        return None
    return HeightMapper(dataset.intrinsics, dataset.world_T_camera, dataset.table_z)


def by_image(samples: list[KeypointSample]) -> list[list[KeypointSample]]:
    """Samples grouped by frame, in order of first appearance."""
    groups: dict[Path, list[KeypointSample]] = {}
    for s in samples:
        groups.setdefault(s.image_path, []).append(s)
    return list(groups.values())


def read_labelled_frame(samples: list[KeypointSample], dataset: CocoDataset, mapper: HeightMapper | None) -> tuple[
        NDArray[np.uint8], NDArray[np.float64] | None, list[NDArray[np.bool_] | None]]:
    """One frame's colour (RGB), heights above the table and each labelled shoe's mask as the detector
    cuts it at inference (heights and masks None without depth or camera)."""
    first = samples[0]
    bgr = cv2.imread(str(first.image_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"{first.image_path}: cannot read the image")
    color = np.asarray(bgr[:, :, ::-1], dtype=np.uint8).copy()
    if mapper is None or first.depth_path is None or dataset.intrinsics is None or dataset.world_T_camera is None:
        return color, None, [None] * len(samples)
    depth = cv2.imread(str(first.depth_path), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise FileNotFoundError(f"{first.depth_path}: cannot read the depth image")
    heights = mapper.heights(depth)
    detector = DepthDetector(dataset.intrinsics, dataset.world_T_camera, dataset.table_z)
    frame = RgbdFrame(color, depth.astype(np.uint16), dataset.intrinsics)
    masks: list[NDArray[np.bool_] | None] = list(masks_for_labels(detector, frame, heights,
                                                                  [s.bbox for s in samples]))
    return color, heights, masks


def make_batch(crops: list[BaseCrop], idx: NDArray[np.int64], rng: np.random.Generator,
               strong: bool = True, size: int = CROP_SIZE) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    imgs, kps, vis = [], [], []
    for i in idx:
        img, kp, v = augment(crops[int(i)], rng, size=size, strong=strong)
        imgs.append(img)
        kps.append(kp)
        vis.append(v)
    return (to_tensor(np.stack(imgs)), torch.tensor(np.stack(kps), dtype=torch.float32),
            torch.tensor(np.array(vis), dtype=torch.bool))


@dataclass
class TrainConfig:
    epochs: int = 24
    batch_size: int = 16
    lr: float = 1e-3
    lr_late: float = 1e-4
    lr_drop: float = 0.85
    alpha: float = ALPHA
    fg_weight: float = 10.0
    val_fraction: float = 0.08
    seed: int = 0
    threads: int = 2
    limit: int | None = None
    strong_augmentation: bool = True
    net: NetConfig = field(default_factory=NetConfig)


def checkpoint_path(out: Path) -> Path:
    return out.with_suffix(".ckpt")


def train(data: str | Path | Sequence[str | Path], out: str | Path, config: TrainConfig | None = None,
          resume: bool = False, progress: bool = True, log: Callable[[str], None] = print,
          init: str | Path | None = None) -> dict[str, Any]:
    """Train and write ``out`` (weights) and ``out.ckpt`` (resumable state); returns the history.

    ``data``: one COCO keypoints folder or several (their shoes are pooled).
    ``init``: a weights file to start from (fine-tuning after a renderer change costs a fraction of
    training from scratch on this CPU); its network config replaces ``config.net``.
    """
    cfg = config or TrainConfig()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    folders = [data] if isinstance(data, (str, Path)) else list(data)
    provenance = weights_provenance([str(f) for f in folders], [dataset_origin(f) for f in folders])
    crops: list[BaseCrop] = []
    for folder in folders:
        dataset = load_coco(folder)
        if not len(dataset):
            raise ValueError(f"{folder}: the dataset has no shoe annotations")
        crops += load_base_crops(dataset, cfg.limit, progress)
    rng = np.random.default_rng(cfg.seed)
    order = rng.permutation(len(crops))
    n_val = max(1, int(len(crops) * cfg.val_fraction)) if len(crops) > 4 else 0
    val_idx, train_idx = order[:n_val], order[n_val:]
    if init is not None:
        start = load_weights(init)
        cfg.net = start.config
        model = start.train()
    else:
        model = KeypointNet(cfg.net)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    history: list[dict[str, float]] = []
    start_epoch = 0
    ckpt = checkpoint_path(out)
    if resume and ckpt.is_file():
        state = torch.load(ckpt, map_location="cpu", weights_only=True)  # tensors and plain data, never code
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        start_epoch, history = int(state["epoch"]), list(state["history"])
        rng = np.random.default_rng(cfg.seed + start_epoch)
        log(f"resumed from {ckpt} at epoch {start_epoch}")
    drop_epoch = int(round(cfg.lr_drop * cfg.epochs))
    sigma = SIGMA_PX * cfg.net.input_size / CROP_SIZE  # the same Gaussian relative to the shoe
    val_rng = np.random.default_rng(12345)
    val_batch = make_batch(crops, val_idx, val_rng, False, cfg.net.input_size) if n_val else None
    for epoch in range(start_epoch, cfg.epochs):
        lr = cfg.lr if epoch < drop_epoch else cfg.lr_late
        for group in opt.param_groups:
            group["lr"] = lr
        model.train()
        perm = rng.permutation(train_idx)
        n_batches = max(1, len(perm) // cfg.batch_size)
        sums = {"loss": 0.0, "mse": 0.0, "ned": 0.0}
        t0 = time.monotonic()
        bar = tqdm(range(n_batches), desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch", disable=not progress)
        for b in bar:
            idx = perm[b * cfg.batch_size:(b + 1) * cfg.batch_size]
            x, kp, vis = make_batch(crops, idx, rng, cfg.strong_augmentation, cfg.net.input_size)
            logits = model(x)
            loss, parts = keypoint_loss(logits, kp, vis, cfg.alpha, cfg.fg_weight, sigma)
            opt.zero_grad()
            loss.backward()
            opt.step()
            for k in sums:
                sums[k] += parts[k]
            bar.set_postfix(loss=f"{sums['loss'] / (b + 1):.4f}", ned=f"{sums['ned'] / (b + 1):.4f}")
        record = {"epoch": epoch + 1, "lr": lr, "seconds": time.monotonic() - t0,
                  **{k: v / n_batches for k, v in sums.items()}}
        if val_batch is not None:
            model.eval()
            with torch.inference_mode():
                _, vparts = keypoint_loss(model(val_batch[0]), val_batch[1], val_batch[2], cfg.alpha, cfg.fg_weight,
                                          sigma)
            record.update({f"val_{k}": v for k, v in vparts.items()})
        history.append(record)
        log(json.dumps(record))
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch + 1,
                    "history": history}, ckpt)
        save_weights(model, out, {"history": history, "data": [str(f) for f in folders],
                                  "provenance": provenance, "init": str(init) if init else None,
                                  "train_config": {
            k: v for k, v in cfg.__dict__.items() if k != "net"}})
    return {"history": history, "weights": str(out), "checkpoint": str(ckpt)}
