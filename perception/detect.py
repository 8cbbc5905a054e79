"""Finding the box and the shoes in a frame, and reading keypoints off heat maps.

:class:`DepthDetector` segments what stands above the table plane (height map from depth) into the
box (the large rectangular ring) and shoes (shoe-sized blobs on the table, or inside the box's floor
region). It is the first detector the design asks for; anything with a ``detect(frame, heights)``
method returning :class:`Detections` can replace it (e.g. a YOLO model like the paper's).

:func:`decode_heatmaps` turns heat maps into keypoints: the arg-max of each map refined to sub-pixel
by the weighted centroid of its 3x3 neighbourhood, and the peak value as the confidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from hal.messages import CameraIntrinsics, RgbdFrame
from perception.box import box_corners, box_from_rim_corners
from perception.box_fit import fit_known_box
from perception.deproject import intersect_plane_z, pixels_per_metre, project


def decode_heatmaps(heat: NDArray[np.float32]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(B x K x H x W heat maps) -> keypoints B x K x 2 (x, y pixels) and confidences B x K (peak value)."""
    hm = np.asarray(heat, np.float32)
    b, k, h, w = hm.shape
    flat = hm.reshape(b, k, h * w)
    idx = flat.argmax(axis=-1)
    peak = np.take_along_axis(flat, idx[..., None], -1)[..., 0].astype(np.float64)
    ys, xs = np.divmod(idx, w)
    pad = np.pad(hm, ((0, 0), (0, 0), (1, 1), (1, 1)), mode="edge")
    offsets = np.arange(-1, 2)
    bi, ki = np.meshgrid(np.arange(b), np.arange(k), indexing="ij")
    win = pad[bi[..., None, None], ki[..., None, None], (ys + 1)[..., None, None] + offsets[:, None],
              (xs + 1)[..., None, None] + offsets[None, :]].astype(np.float64)
    wgt = np.maximum(win - win.min(axis=(-1, -2), keepdims=True), 0.0)
    norm = wgt.sum(axis=(-1, -2))
    norm = np.where(norm > 0, norm, 1.0)
    dx = (wgt * offsets[None, :]).sum(axis=(-1, -2)) / norm
    dy = (wgt * offsets[:, None]).sum(axis=(-1, -2)) / norm
    return np.stack([xs + dx, ys + dy], axis=-1), np.clip(peak, 0.0, 1.0)


def mask_in_bbox(heights: NDArray[np.float64], bbox: tuple[float, float, float, float],
                 min_height: float = 0.012, grow: int = 3) -> NDArray[np.bool_]:
    """The largest raised blob inside a bbox (full-frame mask): a labelled shoe's pixels from depth."""
    hh, ww = heights.shape
    x, y, w, h = (int(round(v)) for v in bbox)
    x0, y0, x1, y1 = max(x - grow, 0), max(y - grow, 0), min(x + w + grow, ww), min(y + h + grow, hh)
    out = np.zeros(heights.shape, bool)
    if x1 <= x0 or y1 <= y0:
        return out
    sub = (np.nan_to_num(heights[y0:y1, x0:x1], nan=0.0) > min_height).astype(np.uint8)
    out[y0:y1, x0:x1] = largest_component(cv2.morphologyEx(sub, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0)
    return out


def bbox_iou(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    """Intersection over union of two (x, y, w, h) boxes."""
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def masks_for_labels(detector: Detector, frame: RgbdFrame, heights: NDArray[np.float64],
                     bboxes: list[tuple[float, float, float, float]],
                     min_iou: float = 0.3) -> list[NDArray[np.bool_]]:
    """Each labelled shoe's mask as inference will see it: the detection that best overlaps its bbox.

    Training and evaluation crop a shoe where the detector would (half of a packed pair, a shoe
    without the box it leans on); a label no detection matches, or whose detection also covers
    another labelled shoe, falls back to :func:`mask_in_bbox`.
    """
    found = detector.detect(frame, heights).shoes
    iou = np.array([[bbox_iou(bbox, d.bbox) for d in found] for bbox in bboxes]).reshape(len(bboxes), len(found))
    masks = []
    for i, bbox in enumerate(bboxes):
        best = int(np.argmax(iou[i])) if len(found) else -1
        # one shoe's detection only: a blob over two labelled shoes (touching on the table) is neither
        alone = best >= 0 and iou[i, best] >= min_iou and int((iou[:, best] >= min_iou).sum()) == 1
        masks.append(found[best].mask if alone else mask_in_bbox(heights, bbox))
    return masks


@dataclass(frozen=True)
class ShoeDetection:
    """A shoe-sized region: bbox (x, y, w, h) pixels, its mask (full frame), whether it is in the box."""

    bbox: tuple[int, int, int, int]
    mask: NDArray[np.bool_]
    in_box: bool = False
    touches_border: bool = False


@dataclass(frozen=True)
class BoxDetection:
    """The box: outer rim contour and corner pixels (4 x 2), rim height above the table (m)."""

    contour: NDArray[np.int32]
    corners_px: NDArray[np.float64]
    rim_height: float
    touches_border: bool = False


@dataclass
class Detections:
    shoes: list[ShoeDetection] = field(default_factory=list)
    box: BoxDetection | None = None
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """What detection decided beyond the frame (the box fitted by its known size)."""


class Detector(Protocol):
    def detect(self, frame: RgbdFrame, heights: NDArray[np.float64]) -> Detections:
        """Box and shoes of a frame, given per-pixel heights above the table (m, NaN = no depth)."""


RIM_BAND_M = 0.012
"""Half-width of the height band the rim is traced in: depth noise on the rim, not a shoe beside it."""


@dataclass
class DepthDetector:
    """Segments objects standing above the table plane; sizes in metres are converted with the camera.

    Objects touching each other are one raised blob, and two cases of that are routine in packing:
    a shoe leaning on the box (pushed or toppled against it, or dropped onto its rim), and the
    packed pair, whose shoes nest inside the box. A shoe leaning on the box is told from the box by
    thickness: the walls, rim and inner faces seen in perspective, are thinner than ``wall_width``
    and every shoe is thicker, so an opening of that width keeps the shoe and drops the walls. The
    packed pair is split on the box's long centre line, which the placement puts between the two
    shoes, when no shoe is left on the table, the box holds one blob and that blob lies on both
    sides of the line (``pair_balance``).
    """

    intrinsics: CameraIntrinsics
    world_T_camera: NDArray[np.float64]
    table_z: float = 0.0
    min_height: float = 0.012
    shoe_area_m2: tuple[float, float] = (0.004, 0.06)
    box_min_side: float = 0.18
    wall_width: float = 0.06
    """Wider than a box wall looks from above (rim and inner face: 5.5 cm at the far side of the default
    box and camera), narrower than any shoe lies (7 cm and more across)."""
    expected_shoes: int = 2
    box_size: tuple[float, float, float] | None = None
    """The box's inner (length, width, height) and ``box_wall`` when the station knows which box it packs
    into (perception.prior): a rim whose traced outline is no box is then fitted by that size
    (perception.box_fit), as when a shoe as high as the rim leans on it."""
    box_wall: float = 0.004
    slimmest_in_box: float | None = None
    """How thin a shoe of the packed type may look lying in the box (perception.prior: part of its section
    across, the rest hidden by the wall beside it); None: ``wall_width``. Inside the box's interior the
    walls are already cut away, and a low, open section on its side against wall B shows only 4-5 cm."""
    pair_balance: float = 0.3
    """Least share of the box's one blob on each side of its centre line for it to be both shoes when
    no shoe is left on the table (a packed pair: 0.36-0.50 on packing frames; one shoe at its
    trisection point: a quarter, at most 0.47, so the balance alone would not do)."""

    def _px_per_m2(self, height: float) -> float:
        return pixels_per_metre(self.intrinsics, self.world_T_camera, self.table_z, height) ** 2

    def detect(self, frame: RgbdFrame, heights: NDArray[np.float64]) -> Detections:
        out = Detections()
        h = np.nan_to_num(heights, nan=0.0)
        mask = (h > self.min_height).astype(np.uint8)
        mask = _morphology(mask, cv2.MORPH_CLOSE, 5)
        mask = _morphology(mask, cv2.MORPH_OPEN, 3)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        px_m2 = self._px_per_m2(0.06)
        comps = sorted(range(1, n), key=lambda i: -stats[i, cv2.CC_STAT_AREA])
        box_label, leaning = self._find_box(np.asarray(labels, np.int32), np.asarray(stats, np.int32), comps, h, out)
        box_region = np.zeros(mask.shape, np.uint8)
        if out.box is not None:
            cv2.fillPoly(box_region, [out.box.contour.astype(np.int32)], 1)
        objects = [labels == i for i in comps if i != box_label]
        if leaning is not None:  # shoes grown onto the box: the thick parts of its blob
            n3, lab3 = cv2.connectedComponents(leaning.astype(np.uint8), connectivity=8)
            objects += [lab3 == j for j in range(1, n3)]
        for comp in objects:
            if box_region[comp].mean() > 0.5:
                continue  # lies inside the box: found below among the shoes in the box
            area = comp.sum() / px_m2
            if area < self.shoe_area_m2[0] * 0.25:
                continue  # specks: noise, not objects
            self._add_shoe(comp, False, area, out)
        if out.box is not None:
            interior = self._box_interior(out.box, mask.shape)
            inside = ((h > self.min_height + 0.008) & interior).astype(np.uint8)
            inside = _morphology(inside, cv2.MORPH_OPEN, 5)
            n2, lab2, st2, _ = cv2.connectedComponentsWithStats(inside, connectivity=8)
            big = [lab2 == j for j in range(1, n2)
                   if st2[j, cv2.CC_STAT_AREA] / px_m2 >= self.shoe_area_m2[0] * 0.5]
            in_box_width = self.wall_width if self.slimmest_in_box is None else min(self.wall_width,
                                                                                     self.slimmest_in_box)
            blobs = [blob for blob in big if self._shoe_thick(blob, in_box_width)]
            if len(blobs) == 1 and len(out.shoes) + 1 < self.expected_shoes:  # the whole pair is in the box
                blobs = self._split_pair(blobs[0], h, out.box)
            for blob in blobs:
                self._add_shoe(blob, True, blob.sum() / px_m2, out)
        return out

    def _shoe_thick(self, blob: NDArray[np.bool_], width: float) -> bool:
        """Whether some part of the blob is ``width`` across (a shoe; a sliver of a shoe leaning over the
        rim into the box, or of a wall, is not)."""
        x, y, w, h = cv2.boundingRect(blob.astype(np.uint8))
        disk = self._wall_disk(width)
        if min(w, h) < disk.shape[0]:
            return False
        r = disk.shape[0]  # zeros around the window: erosion treats what lies beyond it as blob otherwise
        window = cv2.copyMakeBorder(blob[y:y + h, x:x + w].astype(np.uint8), r, r, r, r, cv2.BORDER_CONSTANT, value=0)
        return bool(cv2.erode(window, disk).any())

    def _wall_disk(self, width: float | None = None) -> NDArray[np.uint8]:
        """A disk ``width`` (default ``wall_width``) across, in pixels at shoe height: it fits in any shoe,
        in no wall."""
        side_px = int((self.wall_width if width is None else width) * np.sqrt(self._px_per_m2(0.06))) | 1
        return np.asarray(cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (side_px, side_px)), dtype=np.uint8)

    def _add_shoe(self, comp: NDArray[np.bool_], in_box: bool, area_m2: float, out: Detections) -> None:
        kh, kw = comp.shape
        x, y, w, hh = cv2.boundingRect(comp.astype(np.uint8))
        touches = x <= 1 or y <= 1 or x + w >= kw - 1 or y + hh >= kh - 1
        where = "in the box" if in_box else "on the table"
        if area_m2 > self.shoe_area_m2[1]:
            out.problems.append(f"object of {area_m2 * 1e4:.0f} cm2 {where} at pixels {x},{y},{w},{hh} is too large "
                                "for one shoe (shoes touching each other?)")
            return
        if area_m2 < self.shoe_area_m2[0] and not touches:
            out.problems.append(f"object of {area_m2 * 1e4:.0f} cm2 {where} at pixels {x},{y},{w},{hh} is too small "
                                "for a shoe")
            return
        out.shoes.append(ShoeDetection((x, y, w, hh), comp, in_box, touches))

    def _find_box(self, labels: NDArray[np.int32], stats: NDArray[np.int32], comps: list[int],
                  h: NDArray[np.float64], out: Detections) -> tuple[int, NDArray[np.bool_] | None]:
        """The box's blob label and the shoes leaning on it from outside (None without a box or shoe).

        The rim height comes from the blob's thin parts (a shoe on the rim does not raise it). The rim
        is traced in the band of that height, first over the whole blob, then, if that outline is no
        box (a shoe as high as the rim against it), over the thin parts only.
        """
        kh, kw = labels.shape
        disk = self._wall_disk()
        for i in comps[:3]:
            bx, by, bw, bh = (int(v) for v in stats[i, :4])
            x0, y0, x1, y1 = max(bx - 8, 0), max(by - 8, 0), min(bx + bw + 8, kw), min(by + bh + 8, kh)
            comp = labels[y0:y1, x0:x1] == i  # the work is done in the blob's own window: it is faster
            hs = h[y0:y1, x0:x1]
            thick = (cv2.dilate(cv2.morphologyEx(comp.astype(np.uint8), cv2.MORPH_OPEN, disk),
                                np.ones((9, 9), np.uint8)) > 0) & comp
            walls = comp & ~thick
            if walls.sum() < 50:
                continue  # all of it is shoe-thick: a shoe, not the box
            rim = float(np.percentile(hs[walls], 90))
            at_rim = np.abs(hs - rim) < RIM_BAND_M
            for source in (comp, walls):
                ring = _ring(source & at_rim)
                hull = _ring_hull(ring)
                if hull is not None and self._box_shaped(hull, ring, rim):
                    break
            else:
                hull = self._known_box(comp & at_rim, rim, x0, y0)
                if hull is None:
                    continue
                out.notes.append("box outline traced through something as high as its rim: fitted by the "
                                 "box's known size")
            leaning = _outside(thick, hull)
            hull = hull + np.array([x0, y0], np.int32)
            x, y, w, hh = cv2.boundingRect(hull)
            touches = x <= 1 or y <= 1 or x + w >= kw - 1 or y + hh >= kh - 1
            out.box = BoxDetection(hull.reshape(-1, 2), box_corners(hull), rim, touches)
            if leaning is None:
                return i, None
            full = np.zeros(labels.shape, bool)
            full[y0:y1, x0:x1] = leaning
            return i, full
        return -1, None

    def _known_box(self, at_rim: NDArray[np.bool_], rim: float, x0: int, y0: int) -> NDArray[np.int32] | None:
        """The outline (window pixels) of the box of the known size that the rim's pixels outline, or None."""
        if self.box_size is None:
            return None
        ys, xs = np.nonzero(at_rim)
        if len(xs) < 50:
            return None
        px = np.column_stack([xs + x0, ys + y0]).astype(float)
        xy = intersect_plane_z(px, self.table_z + rim, self.intrinsics, self.world_T_camera)[:, :2]
        fitted = fit_known_box(xy, self.box_size[0], self.box_size[1], self.box_wall)
        if fitted is None:
            return None
        corners = np.column_stack([fitted[0], np.full(4, self.table_z + rim)])
        pixels = project(corners, self.intrinsics, self.world_T_camera)[0]
        return np.asarray(np.round(pixels - np.array([x0, y0])), np.int32).reshape(-1, 1, 2)

    def _box_shaped(self, hull: NDArray[np.int32], ring: NDArray[np.uint8], rim: float) -> bool:
        """Big, rectangular and hollow enough for the open box."""
        filled = cv2.contourArea(hull)
        (_, _), (rw, rh), _ = cv2.minAreaRect(hull)
        if filled <= 0 or rw * rh <= 0:
            return False
        side_m = min(rw, rh) / np.sqrt(self._px_per_m2(rim))
        return bool(side_m >= self.box_min_side and filled / (rw * rh) >= 0.85 and ring.sum() / filled <= 0.8)

    def _split_pair(self, blob: NDArray[np.bool_], h: NDArray[np.float64],
                    box: BoxDetection) -> list[NDArray[np.bool_]]:
        """The blob as one shoe, or as the two shoes of a packed pair either side of the box's centre line."""
        ys, xs = np.nonzero(blob)
        try:
            frame = box_from_rim_corners(self._rim_corners(box), box.rim_height, self.table_z)
        except ValueError:
            return [blob]
        pts = intersect_plane_z(np.column_stack([xs, ys]).astype(float), self.table_z + h[ys, xs], self.intrinsics,
                                self.world_T_camera)
        across = (pts[:, :2] - frame.center[:2]) @ frame.y_axis[:2]
        side = across >= 0.0
        share = min(side.mean(), 1.0 - side.mean())
        if share < self.pair_balance:
            return [blob]
        parts = []
        for keep in (side, ~side):
            part = np.zeros(blob.shape, bool)
            part[ys[keep], xs[keep]] = True
            parts.append(largest_component(part))
        return parts

    def _rim_corners(self, box: BoxDetection) -> NDArray[np.float64]:
        """The box's corner pixels on the plane of its rim (4 x 3, base frame)."""
        return intersect_plane_z(box.corners_px, self.table_z + box.rim_height, self.intrinsics, self.world_T_camera)

    def _box_interior(self, box: BoxDetection, shape: tuple[int, int], wall: float = 0.004,
                      margin: float = 0.008) -> NDArray[np.bool_]:
        """Pixels where the box floor is seen: inside both the inner rim and the floor outline."""
        rim3 = self._rim_corners(box)
        centre = rim3.mean(axis=0)
        ex = rim3[1] - rim3[0]
        ey = rim3[3] - rim3[0]
        ex, ey = ex / max(np.linalg.norm(ex), 1e-9), ey / max(np.linalg.norm(ey), 1e-9)
        delta = wall + margin
        shrink = [p - (np.sign((p - centre) @ ex) * ex + np.sign((p - centre) @ ey) * ey) * delta for p in rim3]
        inner_rim = np.array(shrink)
        floor = inner_rim.copy()
        floor[:, 2] = self.table_z
        m1 = np.zeros(shape, np.uint8)
        m2 = np.zeros(shape, np.uint8)
        cv2.fillPoly(m1, [np.round(project(inner_rim, self.intrinsics, self.world_T_camera)[0]).astype(np.int32)], 1)
        cv2.fillPoly(m2, [np.round(project(floor, self.intrinsics, self.world_T_camera)[0]).astype(np.int32)], 1)
        return (m1 & m2).astype(bool)


def _outside(thick: NDArray[np.bool_], hull: NDArray[np.int32]) -> NDArray[np.bool_] | None:
    """The thick parts of the box's blob lying mostly outside its rim: shoes leaning on it (None if none)."""
    rim_region = np.zeros(thick.shape, np.uint8)
    cv2.fillPoly(rim_region, [hull.reshape(-1, 2)], 1)
    n, lab = cv2.connectedComponents(thick.astype(np.uint8), connectivity=8)
    out = np.zeros(thick.shape, bool)
    for j in range(1, n):
        part = lab == j
        if rim_region[part].mean() < 0.5:
            out |= part
    return out if out.any() else None


def _ring(pixels: NDArray[np.bool_]) -> NDArray[np.uint8]:
    """The rim's pixels with the gaps of depth noise closed."""
    return _morphology(pixels.astype(np.uint8), cv2.MORPH_CLOSE, 7)


def _ring_hull(ring: NDArray[np.uint8]) -> NDArray[np.int32] | None:
    """Convex hull of the rim's pieces (a shoe on the rim breaks it; specks under 5 % of it are left out)."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats(ring, connectivity=8)
    if n <= 1:
        return None
    big = stats[1:, cv2.CC_STAT_AREA].max()
    keep = [j for j in range(1, n) if stats[j, cv2.CC_STAT_AREA] >= 0.05 * big]
    ys, xs = np.nonzero(np.isin(lab, keep))
    if len(xs) < 4:
        return None
    return np.asarray(cv2.convexHull(np.column_stack([xs, ys]).astype(np.int32)), dtype=np.int32)


def largest_component(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The largest 8-connected blob of a mask (the mask itself if it has one blob or none)."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask
    largest: NDArray[np.bool_] = lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return largest


def _morphology(mask: NDArray[np.uint8], operation: int, size: int) -> NDArray[np.uint8]:
    """``operation`` (cv2.MORPH_OPEN, CLOSE) of a 0/1 mask with a ``size`` x ``size`` square."""
    return np.asarray(cv2.morphologyEx(mask, operation, np.ones((size, size), np.uint8)), dtype=np.uint8)
