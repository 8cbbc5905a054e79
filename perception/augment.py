"""Training-time augmentation per the paper: random padding, flipping, rotation, background
replacement and colour filtering.

Each labelled shoe is first cut out once as a larger "base crop", turned so its axis lies horizontal
(plus its mask from depth, for background replacement),
so an epoch never touches the full frames again; every draw then warps the base crop into a fresh
CROP_SIZE sample with one affine map, which moves the keypoints exactly with the pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.crop import CROP_SIZE, apply_matrix, axis_bbox, axis_crop_matrix, crop_matrix, shoe_axis, warp

BASE_SIZE = 176
BASE_PAD = 1.8


@dataclass(frozen=True)
class BaseCrop:
    """A shoe cut out with a wide margin: colour, foreground mask, keypoints and bbox in its pixels."""

    color: NDArray[np.uint8]
    mask: NDArray[np.uint8]
    keypoints: NDArray[np.float64]
    visible: tuple[bool, ...]
    bbox: tuple[float, float, float, float]


def make_base_crop(color: NDArray[np.uint8], shoe_mask: NDArray[np.bool_] | None, keypoints: NDArray[np.float64],
                   visible: tuple[bool, ...], bbox: tuple[float, float, float, float]) -> BaseCrop:
    """Cut a shoe out with its axis turned horizontal (as :func:`perception.crop.shoe_crop_matrix` does)."""
    centre, length, width, angle = shoe_axis(shoe_mask, bbox)
    m = axis_crop_matrix(centre, length, width, angle, BASE_SIZE, BASE_PAD)
    c = np.asarray(warp(color, m, BASE_SIZE), dtype=np.uint8)
    if shoe_mask is not None:
        mask = np.asarray(cv2.warpAffine(shoe_mask.astype(np.uint8), m, (BASE_SIZE, BASE_SIZE),
                                         flags=cv2.INTER_NEAREST), dtype=np.uint8)
    else:
        mask = np.ones((BASE_SIZE, BASE_SIZE), np.uint8)
    s = BASE_SIZE / (max(length, width, 1.0) * BASE_PAD)
    bb = axis_bbox((BASE_SIZE / 2, BASE_SIZE / 2), length * s, width * s)
    return BaseCrop(c, mask, apply_matrix(m, keypoints), visible, bb)


def _random_background(rng: np.random.Generator, size: int) -> NDArray[np.float32]:
    base = rng.uniform(40, 220, 3).astype(np.float32)
    noise = cv2.resize(rng.normal(0, 1, (size // 8, size // 8)).astype(np.float32), (size, size),
                       interpolation=cv2.INTER_CUBIC)
    return np.clip(base + noise[..., None] * rng.uniform(5, 30), 0, 255)


def color_filter(img: NDArray[np.float32], rng: np.random.Generator) -> NDArray[np.float32]:
    """Random brightness, contrast, per-channel gain, hue rotation, blur and noise."""
    img = img * rng.uniform(0.7, 1.3) + rng.uniform(-25, 25)
    mean = img.mean()
    img = (img - mean) * rng.uniform(0.7, 1.3) + mean
    img = img * rng.uniform(0.85, 1.15, 3).astype(np.float32)
    if rng.random() < 0.3:
        hsv = cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_RGB2HSV)
        hsv[..., 0] = ((hsv[..., 0].astype(int) + int(rng.integers(-12, 13))) % 180).astype(np.uint8)
        img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB).astype(np.float32)
    if rng.random() < 0.3:
        img = np.asarray(cv2.GaussianBlur(img, (3, 3), rng.uniform(0.3, 1.2)), dtype=np.float32)
    img = img + rng.normal(0, rng.uniform(0, 6), img.shape).astype(np.float32)
    return np.clip(img, 0, 255)


def augment(base: BaseCrop, rng: np.random.Generator, size: int = CROP_SIZE, strong: bool = True) -> tuple[
        NDArray[np.uint8], NDArray[np.float64], tuple[bool, ...]]:
    """One augmented CROP_SIZE sample: image (S x S x 3 uint8), keypoints (5 x 2 crop px), visibility."""
    if strong:
        pad = rng.uniform(1.1, 1.4)
        angle = rng.uniform(-12, 12)
        flip = bool(rng.random() < 0.5)
        shift = (rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05))
    else:
        pad, angle, flip, shift = 1.25, 0.0, False, (0.0, 0.0)
    m = crop_matrix(base.bbox, size, pad, angle, flip, shift)
    img = warp(base.color, m, size).astype(np.float32)
    if strong:
        if rng.random() < 0.3:
            mask = warp(base.mask, m, size, nearest=True).astype(np.float32)[..., None]
            img = img * mask + _random_background(rng, size) * (1 - mask)
        img = color_filter(img, rng)
    return img.astype(np.uint8), apply_matrix(m, base.keypoints), base.visible
