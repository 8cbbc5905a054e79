"""The perception pipeline: RGB-D frame -> box, shoes (keypoints, state, pose, grasp, W/H), problems.

Detect (depth segmentation, replaceable) -> crop each shoe -> KeypointNet -> keypoints with
confidence -> state (eq. s1) -> deproject keypoints with depth to the base frame -> pose (toe-heel
midpoint, yaw heel->toe = grasp yaw, eq. 5), W and H as the shoe lies -> box keypoints from its
contour. A frame that cannot be read as a scene (black, no depth, no box, a shoe partly out of
view, not a pair) gives a :class:`Perception` whose ``problems`` say so; nothing is invented and no
exception reaches the caller.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import torch
from numpy.typing import NDArray

from domain.perceived import KEYPOINT_NAMES, PerceivedBox, PerceivedShoe, Perception
from domain.scene import default_camera_pose
from hal.messages import CameraIntrinsics, D415_COLOR_640x480, RgbdFrame
from perception.box import box_from_rim_corners
from perception.crop import CROP_SIZE, apply_matrix, invert_matrix, shoe_crop_matrix, warp
from perception.deproject import HeightMapper, intersect_plane_z, pixels_per_metre
from perception.detect import BoxDetection, DepthDetector, Detector, ShoeDetection, decode_heatmaps
from perception.geometry import (
    HEEL,
    TOE,
    VISIBILITY_THRESHOLD,
    classify_state,
    grasp_yaw,
    section_size,
    shoe_position,
)
from perception.network import KeypointNet, load_weights
from perception.prior import ShoePrior, allowed_state, complete_ends, size_or_section
from perception.split import FootprintMemory

SHIPPED_WEIGHTS = Path(__file__).with_name("weights") / "keypointnet.pt"


class KeypointModel:
    """KeypointNet on CPU: batches of crops in, keypoints (crop pixels) and confidences out."""

    def __init__(self, weights: str | Path | None = None, threads: int | None = None) -> None:
        self.net: KeypointNet = load_weights(weights or SHIPPED_WEIGHTS)
        self.size = self.net.config.input_size
        raw = self.net.extra.get("threshold", VISIBILITY_THRESHOLD)
        self.threshold: float | list[float] = [float(v) for v in raw] if isinstance(raw, list) else float(raw)
        """Visibility threshold calibrated on held-out data (``cell perception calibrate``), else the default."""
        if threads:
            torch.set_num_threads(threads)

    def __call__(self, crops: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x = torch.from_numpy(np.ascontiguousarray(crops.transpose(0, 3, 1, 2))).float().div_(255.0).sub_(0.5)
        with torch.inference_mode():
            logits = self.net(x).numpy()
        return decode_heatmaps(logits)


def local_height(heights: NDArray[np.float64], mask: NDArray[np.bool_], px: NDArray[np.float64],
                 radius: int = 4) -> float:
    """Median height of the object's own pixels around a pixel (edges and holes excluded); NaN if none."""
    hh, ww = heights.shape
    x, y = int(round(px[0])), int(round(px[1]))
    for r in (radius, 2 * radius, 4 * radius):
        x0, x1, y0, y1 = max(x - r, 0), min(x + r + 1, ww), max(y - r, 0), min(y + r + 1, hh)
        if x1 <= x0 or y1 <= y0:
            continue
        win = heights[y0:y1, x0:x1][mask[y0:y1, x0:x1]]
        win = win[np.isfinite(win)]
        if len(win) >= 3:
            return float(np.median(win))
    return float("nan")


FLYING_PIXEL_M = 0.08
"""A depth pixel this far above the median of its 3x3 neighbourhood is an edge artefact, not the shoe
(a median filter itself would also flatten a top shoe's collar, its highest point, by 10 mm)."""

MIN_PART_M2 = 0.008
"""Least top-view area of each part when two touching shoes are parted (a shoe shows 0.02-0.03 m2)."""

PARTLY_HIDDEN = 0.75
"""A box shoe showing less than this share of the pixels of its last view is read from that view instead."""

STILL_IN_BOX = 0.7
"""Share of a detection's pixels inside a last-frame box shoe's mask for it to be that shoe, lying still
(a contact drop nudges the first shoe a few millimetres: 0.77 of a slim one's sliver on packing frames;
the second shoe, beside it, has about half its pixels there)."""

RIM_CLEARANCE_M = 0.02
"""How far a shoe in the box may reach above the rim and still count as packed (the simulator's own
tolerance; a lid still closes on a soft upper)."""


def unseat_above_rim(in_box: list[PerceivedShoe], box: PerceivedBox,
                     ) -> tuple[list[PerceivedShoe], list[PerceivedShoe], list[str]]:
    """Split the box's shoes into those seated in it and those standing above its rim, with a note each.

    A shoe that stands above the rim rests on a wall or on the other shoe (a contact drop that caught
    the rim): eqs. 6-9 alone would pass it as packed. It is not in the box, so it is given back as a
    shoe to place again, as the simulator's truth would count it, rather than a problem that ends the
    pair: the planner then picks it off the rim like any shoe on the table.
    """
    rim = box.size[2] + RIM_CLEARANCE_M
    seated = [s for s in in_box if s.height <= rim]
    unseated = [s for s in in_box if s.height > rim]
    notes = [f"shoe at pixels {s.pixel_bbox} reaches {(s.height - box.size[2]) * 1e3:.0f} mm above the rim: it "
             "rests on a wall or on the other shoe, not fully in the box; taken as a shoe to place again"
             for s in unseated]
    return seated, unseated, notes


class Perceiver:
    """Perceives box and shoes in one RGB-D frame (see module docstring)."""

    def __init__(self, weights: str | Path | None = None, intrinsics: CameraIntrinsics = D415_COLOR_640x480,
                 world_T_camera: NDArray[np.float64] | None = None, table_z: float = 0.0,
                 threshold: float | list[float] | None = None, expected_shoes: int = 2, detector: Detector | None = None,
                 box_wall: float = 0.004, model: KeypointModel | None = None) -> None:
        self.intrinsics = intrinsics
        self.world_T_camera = default_camera_pose() if world_T_camera is None else np.asarray(world_T_camera, float)
        self.table_z = table_z
        self.expected_shoes = expected_shoes
        self.box_wall = box_wall
        self.model = model or KeypointModel(weights)
        self.threshold = self.model.threshold if threshold is None else threshold
        self.prior: ShoePrior | None = None
        """The type being packed (:meth:`expect_pair`), or None."""
        self.footprints: FootprintMemory | None = None
        """The pair's shoes' last footprints once :meth:`expect_pair` was called; before, each frame is
        perceived alone, as the paper does."""
        self.box_shoes_seen: list[tuple[NDArray[np.bool_], PerceivedShoe]] = []
        """The box's shoes of the last frame with their masks, once :meth:`expect_pair` was called: a
        shoe still lying there, now partly hidden or with its ends missed, keeps the pose of its fuller
        view (:meth:`_still_in_box`)."""
        self.heights = HeightMapper(intrinsics, self.world_T_camera, table_z)
        self.detector: Detector = detector or DepthDetector(intrinsics, self.world_T_camera, table_z,
                                                                 expected_shoes=expected_shoes)

    def perceive(self, frame: RgbdFrame) -> Perception:
        """One perception of the frame; never raises for bad input (see ``problems``)."""
        t0 = time.perf_counter()
        try:
            return self._perceive(frame, t0)
        except Exception as exc:  # a last guard: the tree must get a result, not a traceback
            return Perception(problems=(f"perception failed: {type(exc).__name__}: {exc}",), table_z=self.table_z,
                              stamp=frame.stamp if isinstance(frame, RgbdFrame) else 0.0)

    def _perceive(self, frame: RgbdFrame, t0: float) -> Perception:
        problems: list[str] = []
        notes: list[str] = []
        k = self.intrinsics
        if frame.depth.shape != (k.height, k.width):
            return Perception(problems=(f"frame is {frame.depth.shape[1]}x{frame.depth.shape[0]}, the perceiver "
                                        f"is set up for {k.width}x{k.height}",), table_z=self.table_z,
                              stamp=frame.stamp)
        if int(np.max(frame.color)) < 12:
            problems.append("colour image is black (camera covered, lights off or no image)")
        depth = np.asarray(frame.depth)
        if depth.dtype.kind == "f":  # a float depth image: NaN and inf are missing readings
            depth = np.where(np.isfinite(depth), depth, 0.0)
        valid = depth > 0
        if valid.mean() < 0.2:
            problems.append(f"depth image has almost no readings ({valid.mean():.0%} valid pixels)")
        if problems:
            return Perception(problems=tuple(problems), table_z=self.table_z, stamp=frame.stamp)
        heights = self.heights.heights(depth)
        table_level = float(np.nanmedian(heights))
        if abs(table_level) > 0.03:
            return Perception(problems=(f"the table is not where expected: median height {table_level:+.3f} m "
                                        "(check table_z and the camera extrinsics)",), table_z=self.table_z,
                              stamp=frame.stamp)
        t1 = time.perf_counter()
        det = self.detector.detect(frame, heights)
        problems.extend(det.problems)
        notes.extend(det.notes)
        detected = det.shoes
        if self.footprints is not None:
            min_pixels = int(MIN_PART_M2 * self._px_per_m(0.06) ** 2)
            detected, parted = self.footprints.split(detected, min_pixels)
            notes.extend(parted)
            self.footprints.remember(detected)
        t2 = time.perf_counter()
        box = self._box(det.box, problems)
        candidates: list[ShoeDetection] = []
        for d in detected:
            if d.touches_border:
                problems.append(f"a shoe is partly out of view at pixels {d.bbox} (no pose given)")
            else:
                candidates.append(d)
        shoes: list[PerceivedShoe] = []
        in_box: list[PerceivedShoe] = []
        boxed: list[tuple[NDArray[np.bool_], PerceivedShoe]] = []
        used: list[NDArray[np.bool_]] = []  # last frame's box shoes already kept for a detection of this one
        if candidates:
            # H is read near the top of a shoe's heights, where the camera's flying pixels at depth edges
            # (up to 0.25 m too high beside a wall) would decide it: those far above their 3x3 median go
            median = cv2.medianBlur(np.nan_to_num(heights, nan=0.0).astype(np.float32), 3).astype(np.float64)
            surface = np.where(heights - median > FLYING_PIXEL_M, np.nan, heights)  # heights, flying pixels dropped
            mats = [shoe_crop_matrix(d.mask, d.bbox, self.model.size) for d in candidates]
            crops = np.stack([warp(frame.color, m, self.model.size) for m in mats])
            kp_crop, conf = self.model(crops)
            for d, m, kp, c in zip(candidates, mats, kp_crop, conf, strict=True):
                failed: list[str] = []
                shoe = self._shoe(d, apply_matrix(invert_matrix(m), kp), c, heights, surface, failed, notes)
                memory = self._still_in_box(d, used) if d.in_box else None
                seen = 0.0 if memory is None else float(d.mask.sum()) / max(float(memory[0].sum()), 1.0)
                if memory is not None and ((shoe is None and failed) or seen < PARTLY_HIDDEN):
                    why = failed[0] if shoe is None and failed else (f"shoe at pixels {d.bbox} in the box shows "
                                                                    f"{seen:.0%} of its last view")
                    notes.append(f"{why}, but it lies where a shoe in the box lay: that view's pose is kept")
                    boxed.append(memory)  # its fuller view stays the one to compare with
                    used.append(memory[0])
                    shoe = memory[1]
                else:
                    problems.extend(failed)
                    if shoe is not None and d.in_box:
                        boxed.append((d.mask, shoe))
                if shoe is not None:
                    (in_box if d.in_box else shoes).append(shoe)
        t3 = time.perf_counter()
        if box is not None:
            in_box, unseated, unseat_notes = unseat_above_rim(in_box, box)
            shoes.extend(unseated)
            notes.extend(unseat_notes)
        if self.footprints is not None:  # a frame whose count is off (a blob of two shoes) is no view to keep
            count_ok = len(detected) == self.expected_shoes
            self.box_shoes_seen = [(mask, shoe) for mask, shoe in boxed if count_ok and any(shoe is s for s in in_box)]
        found = len(detected)  # every shoe seen counts, with a pose or not
        if found == 0:
            problems.append("no shoe found")
        elif found != self.expected_shoes:
            problems.append(f"found {found} shoe{'s' if found != 1 else ''} ({len(shoes)} with a pose on the table, "
                            f"{len(in_box)} in the box), expected {self.expected_shoes}")
        timings = {"prepare_ms": (t1 - t0) * 1e3, "detect_ms": (t2 - t1) * 1e3, "keypoints_ms": (t3 - t2) * 1e3,
                   "total_ms": (time.perf_counter() - t0) * 1e3}
        return Perception(tuple(shoes), box, tuple(in_box), tuple(problems), self.table_z, frame.stamp, timings,
                          tuple(notes))

    def _px_per_m(self, height: float) -> float:
        return pixels_per_metre(self.intrinsics, self.world_T_camera, self.table_z, height)

    def _box(self, det: BoxDetection | None, problems: list[str]) -> PerceivedBox | None:
        if det is None:
            problems.append("box not found")
            return None
        if det.touches_border:
            problems.append("the box is partly out of view (no box pose given)")
            return None
        corners = intersect_plane_z(det.corners_px, self.table_z + det.rim_height, self.intrinsics,
                                    self.world_T_camera)
        try:
            return box_from_rim_corners(corners, det.rim_height, self.table_z, self.box_wall)
        except ValueError as exc:
            problems.append(f"box contour unusable: {exc}")
            return None

    def expect_pair(self, prior: ShoePrior | None) -> None:
        """A new pair starts: perceive knowing its type (perception.prior; None: a type the catalogue
        does not hold) and the footprints of its shoes from frame to frame (perception.split)."""
        self.prior = prior
        self.footprints = FootprintMemory(self.expected_shoes)
        self.box_shoes_seen = []
        if isinstance(self.detector, DepthDetector):
            self.detector.box_size = None if prior is None else prior.box_size
            self.detector.slimmest_in_box = None if prior is None else prior.slimmest_in_box
            if prior is not None:
                self.detector.box_wall = prior.box_wall

    def _still_in_box(self, det: ShoeDetection, used: list[NDArray[np.bool_]]) -> tuple[NDArray[np.bool_],
                                                                                          PerceivedShoe] | None:
        """The last frame's shoe in the box that this detection lies within (STILL_IN_BOX of its pixels in
        that shoe's mask), with that mask, at this detection's pixels; None if there is none, or if it
        was kept for another detection of this frame already (``used``: one shoe is one shoe).

        Once the second shoe lies beside the first, the wall and the second shoe hide most of the first
        (a slender one shows a 3-4 cm sliver): too little for the network to find its toe and heel, or
        to read its side and size right. But a shoe in the box does not move unless the robot moves it,
        and the frame says it lies where it was: its fuller view's pose is the better one.
        """
        for mask, shoe in self.box_shoes_seen:
            if any(mask is u for u in used):
                continue
            if mask.shape == det.mask.shape and (mask & det.mask).sum() >= STILL_IN_BOX * det.mask.sum():
                return mask, replace(shoe, pixel_bbox=det.bbox)
        return None

    def _shoe(self, det: ShoeDetection, kp_px: NDArray[np.float64], conf: NDArray[np.float64],
              heights: NDArray[np.float64], surface: NDArray[np.float64],
              problems: list[str], notes: list[str]) -> PerceivedShoe | None:
        prior = self.prior
        where = f"shoe at pixels {det.bbox}"
        if prior is None:
            state, side, visible = classify_state(conf, self.threshold, kp_px)
        else:
            state, side, visible, note = allowed_state(conf, self.threshold, kp_px, prior)
            if note is not None:
                notes.append(f"{where}: {note}")
            if state not in prior.stable_states:
                problems.append(f"{where}: read {state}, a state a {prior.shoe_type} cannot rest in; no pose given")
                return None
        ys, xs = np.nonzero(det.mask)
        mask_h = heights[ys, xs]
        fallback = float(np.nanmedian(mask_h)) if np.isfinite(mask_h).any() else float("nan")
        if not np.isfinite(fallback):
            problems.append(f"{where}: no depth on the shoe; no pose given")
            return None
        if prior is not None and visible[TOE] != visible[HEEL]:
            completed = complete_ends(kp_px, visible, det.mask, prior.length * self._px_per_m(fallback))
            if completed is not None:
                kp_px, note = completed
                visible = tuple(True if i in (TOE, HEEL) else v for i, v in enumerate(visible))
                notes.append(f"{where}: {note}")
        if not (visible[TOE] and visible[HEEL]):
            problems.append(f"{where}: toe or heel not found (confidence toe {conf[TOE]:.2f}, "
                            f"heel {conf[HEEL]:.2f}); no pose given")
            return None
        hs = np.array([local_height(heights, det.mask, p) for p in kp_px])
        hs = np.where(np.isfinite(hs), hs, fallback)
        points = intersect_plane_z(kp_px, self.table_z + hs, self.intrinsics, self.world_T_camera)
        yaw = grasp_yaw(points[HEEL], points[TOE])
        sel = np.isfinite(mask_h)
        px = np.column_stack([xs, ys])[sel].astype(float)
        xy = intersect_plane_z(px, self.table_z + mask_h[sel], self.intrinsics, self.world_T_camera)[:, :2]
        try:
            width, height = section_size(xy, surface[ys, xs], yaw)
        except ValueError as exc:
            problems.append(f"{where}: {exc}")
            return None
        if prior is not None and not det.in_box:  # in the box a high H is news: a shoe resting on the rim
            width, height, note = size_or_section(width, height, state, prior)
            if note is not None:
                notes.append(f"{where}: {note}")
        length = float(np.linalg.norm(points[TOE, :2] - points[HEEL, :2]))
        return PerceivedShoe(points, visible, tuple(float(c) for c in conf), state, side,
                             shoe_position(points[TOE], points[HEEL], self.table_z), yaw, width, height, length,
                             det.bbox)


__all__ = ["CROP_SIZE", "KEYPOINT_NAMES", "SHIPPED_WEIGHTS", "KeypointModel", "Perceiver"]
