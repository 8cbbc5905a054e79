"""Two touching shoes seen as one blob, parted by where the one that stayed lay in the frame before.

A topple or a push can roll a shoe against its partner: in depth the two are then one raised blob,
often with no valley between them, and on the camera's packing frames this ended a quarter of the
failed pairs (seeds 9100-9109: 26 of 55, "found 1 shoe, expected 2"). Between two perceptions the
robot moves at most one shoe, and the camera does not move, so the other shoe still covers the
pixels it covered before: the blob's part over that old footprint is that shoe, the rest is the one
the robot moved. :class:`FootprintMemory` keeps the last footprints of a pair's shoes for that.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.detect import ShoeDetection, largest_component

STAYED_SHARE = 0.8
"""Share of a shoe's last footprint the blob must cover for that shoe to have stayed where it lay: a
mask's edges wander a pixel or two between frames and a shoe toppled against another hides some of
it (88 % of a footprint that stayed was covered on a frame of seed 9107)."""


def _bbox(mask: NDArray[np.bool_]) -> tuple[int, int, int, int]:
    x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
    return int(x), int(y), int(w), int(h)


def split_by_footprint(blob: NDArray[np.bool_], footprints: list[NDArray[np.bool_]],
                       min_pixels: int) -> tuple[NDArray[np.bool_], NDArray[np.bool_]] | None:
    """The two shoes of a blob of two (the one that stayed first), or None if it is not that.

    One earlier footprint inside the blob (:data:`STAYED_SHARE`): that shoe stayed, and what is left
    of the blob beyond it is the shoe that was moved. Both inside: neither moved (a perception
    again, a motion that missed), and each keeps its footprint. Each part must be a shoe's worth
    of pixels (``min_pixels``), in one piece.
    """
    stayed = [f for f in footprints if f.any() and (f & blob).sum() >= STAYED_SHARE * f.sum()]
    if len(stayed) not in (1, 2):
        return None
    kernel = np.ones((3, 3), np.uint8)
    still = blob & (cv2.dilate(stayed[0].astype(np.uint8), kernel) > 0)
    rest = blob & ~still if len(stayed) == 1 else blob & ~still & (cv2.dilate(stayed[1].astype(np.uint8), kernel) > 0)
    rest = cv2.morphologyEx(rest.astype(np.uint8), cv2.MORPH_OPEN, np.ones((7, 7), np.uint8)) > 0
    moved = largest_component(rest)
    if still.sum() < min_pixels or moved.sum() < min_pixels:
        return None
    return still, moved


class FootprintMemory:
    """The footprints (masks) of a pair's shoes in the last frame that showed them all, apart or parted."""

    def __init__(self, expected_shoes: int = 2) -> None:
        self.expected_shoes = expected_shoes
        self._footprints: list[NDArray[np.bool_]] = []

    def remember(self, shoes: list[ShoeDetection]) -> None:
        """Keep this frame's footprints if it showed every shoe apart (else the older ones still hold)."""
        if len(shoes) == self.expected_shoes and not any(s.touches_border for s in shoes):
            self._footprints = [s.mask for s in shoes]

    def split(self, shoes: list[ShoeDetection], min_pixels: int) -> tuple[list[ShoeDetection], list[str]]:
        """The detections with a blob of two shoes on the table parted (and a note for each), when fewer
        shoes than expected were found and the last footprints tell them apart."""
        if not self._footprints or len(shoes) >= self.expected_shoes:
            return shoes, []
        out: list[ShoeDetection] = []
        notes: list[str] = []
        for shoe in shoes:
            parts = None if shoe.in_box or shoe.touches_border else split_by_footprint(
                shoe.mask, self._footprints, min_pixels)
            if parts is None:
                out.append(shoe)
                continue
            out += [ShoeDetection(_bbox(m), m, False, False) for m in parts]
            notes.append(f"two touching shoes at pixels {shoe.bbox} parted where one of them lay in the last frame")
        return out, notes


__all__ = ["STAYED_SHARE", "FootprintMemory", "split_by_footprint"]
