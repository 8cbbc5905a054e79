"""Square crops around a detection: the same affine map for training samples and for inference.

KeypointNet sees a shoe in a CROP_SIZE x CROP_SIZE image whose side is ``pad`` times the longer bbox
side, centred on the bbox. One 2x3 affine matrix maps image pixels to crop pixels (with optional
rotation and mirror for augmentation), so keypoints go back to the image with its inverse.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

CROP_SIZE = 128
"""Input and heat-map side of KeypointNet (pixels)."""
DEFAULT_PAD = 1.25
"""Crop side over the longer side of the detection box at inference."""


def crop_matrix(bbox: tuple[float, float, float, float], size: int = CROP_SIZE, pad: float = DEFAULT_PAD,
                angle_deg: float = 0.0, flip: bool = False,
                shift: tuple[float, float] = (0.0, 0.0)) -> NDArray[np.float64]:
    """2x3 affine image->crop matrix for a bbox (x, y, w, h); ``shift`` moves the centre (fraction of side)."""
    x, y, w, h = bbox
    side = max(w, h, 1.0) * pad
    cx, cy = x + w / 2 + shift[0] * side, y + h / 2 + shift[1] * side
    s = size / side
    a = np.radians(angle_deg)
    c, sn = np.cos(a) * s, np.sin(a) * s
    m = np.array([[c, sn, 0.0], [-sn, c, 0.0]])
    m[:, 2] = np.array([size / 2, size / 2]) - m[:, :2] @ np.array([cx, cy])
    if flip:
        m[0] = -m[0]
        m[0, 2] += size
    return m


def apply_matrix(m: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Map N x 2 points with a 2x3 affine matrix."""
    pts = np.asarray(points, float).reshape(-1, 2)
    return pts @ m[:, :2].T + m[:, 2]


def invert_matrix(m: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(cv2.invertAffineTransform(m), dtype=np.float64)


def warp(image: NDArray[Any], m: NDArray[np.float64], size: int = CROP_SIZE,
         nearest: bool = False) -> NDArray[Any]:
    """The crop of ``image`` under ``m`` (border replicated so padding looks like the table)."""
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    warped: NDArray[Any] = cv2.warpAffine(image, m, (size, size), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    return warped


def mask_axis(mask: NDArray[np.bool_]) -> tuple[tuple[float, float], float, float, float]:
    """Centre (x, y), length along and across the principal axis (pixels) and its angle (deg) of a mask.

    The crop is turned so this axis (a shoe's heel-toe line, whatever its state) lies horizontal:
    the network then only has to tell the toe end from the heel end, not find the shoe's heading.
    """
    ys, xs = np.nonzero(mask)
    if len(xs) < 5:
        raise ValueError("mask_axis: the mask has fewer than 5 pixels")
    pts = np.column_stack([xs, ys]).astype(np.float64)
    centre = pts.mean(axis=0)
    cov = np.cov((pts - centre).T)
    evals, evecs = np.linalg.eigh(cov)
    major = evecs[:, int(np.argmax(evals))]
    angle = float(np.degrees(np.arctan2(major[1], major[0])))
    along = (pts - centre) @ major
    across = (pts - centre) @ np.array([-major[1], major[0]])
    lo, hi = np.percentile(along, [0.5, 99.5])
    lo2, hi2 = np.percentile(across, [0.5, 99.5])
    mid = centre + major * (lo + hi) / 2 + np.array([-major[1], major[0]]) * (lo2 + hi2) / 2
    return (float(mid[0]), float(mid[1])), float(hi - lo + 1), float(hi2 - lo2 + 1), angle


def axis_bbox(centre: tuple[float, float], length: float, width: float) -> tuple[float, float, float, float]:
    """An upright bbox of a shoe after its crop has been turned so its axis lies horizontal."""
    return (centre[0] - length / 2, centre[1] - width / 2, length, width)


def axis_crop_matrix(centre: tuple[float, float], length: float, width: float, angle_deg: float,
                     size: int = CROP_SIZE, pad: float = DEFAULT_PAD, extra_angle_deg: float = 0.0,
                     flip: bool = False, shift: tuple[float, float] = (0.0, 0.0)) -> NDArray[np.float64]:
    """Image->crop matrix that centres the shoe and turns its axis (``angle_deg``) to horizontal."""
    return crop_matrix(axis_bbox(centre, length, width), size, pad, angle_deg + extra_angle_deg, flip, shift)


def shoe_axis(mask: NDArray[np.bool_] | None, bbox: tuple[float, float, float, float]) -> tuple[
        tuple[float, float], float, float, float]:
    """:func:`mask_axis` of the shoe's mask, or (without usable mask) the bbox's own long axis."""
    if mask is not None and int(mask.sum()) >= 50:
        return mask_axis(mask)
    x, y, w, h = bbox
    centre = (x + w / 2, y + h / 2)
    return (centre, float(w), float(h), 0.0) if w >= h else (centre, float(h), float(w), 90.0)


def shoe_crop_matrix(mask: NDArray[np.bool_] | None, bbox: tuple[float, float, float, float],
                     size: int = CROP_SIZE, pad: float = DEFAULT_PAD) -> NDArray[np.float64]:
    """The inference crop of one shoe: centred, axis horizontal, ``pad`` times its length wide."""
    centre, length, width, angle = shoe_axis(mask, bbox)
    return axis_crop_matrix(centre, length, width, angle, size, pad)
