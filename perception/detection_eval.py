"""Detection as the paper measures it: AP at IoU 0.5 against the labelled shoes, and what went wrong.

KeypointNet is scored on crops of the labelled boxes (perception.evaluate); the pipeline crops the
detector's boxes instead, so detection is measured apart: every frame of a labelled set with depth
and its camera goes through the station's detector (:class:`perception.detect.DepthDetector`), and
its shoe boxes are matched to the labelled ones (greedy by IoU, at least 0.5). Besides AP50:

- ``missed``: labelled shoes no detection matches;
- ``merged``: detections that hold two or more labelled shoes (half of each box or more inside it):
  touching shoes seen as one;
- ``extra``: detections that match no labelled shoe.

The depth detector gives no score (a blob is a shoe or not), so its precision-recall curve is one
point and AP50, the area under it, is precision x recall.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from hal.messages import RgbdFrame
from perception.dataset import CocoDataset
from perception.detect import DepthDetector, bbox_iou
from perception.train import by_image, height_mapper

IOU = 0.5


def _inside(label: tuple[float, float, float, float], det: tuple[float, float, float, float]) -> float:
    """Share of the labelled box that lies inside the detection's."""
    ix = max(0.0, min(label[0] + label[2], det[0] + det[2]) - max(label[0], det[0]))
    iy = max(0.0, min(label[1] + label[3], det[1] + det[3]) - max(label[1], det[1]))
    area = label[2] * label[3]
    return ix * iy / area if area > 0 else 0.0


def evaluate_detection(dataset: CocoDataset) -> dict[str, Any] | None:
    """AP50, precision, recall and the missed, merged and extra counts over the set (None without depth)."""
    mapper = height_mapper(dataset)
    if mapper is None or dataset.intrinsics is None or dataset.world_T_camera is None:
        return None
    detector = DepthDetector(dataset.intrinsics, dataset.world_T_camera, dataset.table_z)
    labelled = matched = detected = merged = frames = 0
    for samples in by_image(dataset.samples):
        if samples[0].depth_path is None:
            continue
        depth = cv2.imread(str(samples[0].depth_path), cv2.IMREAD_UNCHANGED)
        color = cv2.imread(str(samples[0].image_path), cv2.IMREAD_COLOR)
        if depth is None or color is None:
            raise FileNotFoundError(f"{samples[0].image_path}: cannot read the frame or its depth")
        frames += 1
        heights = mapper.heights(depth)
        rgb = np.ascontiguousarray(color[:, :, ::-1], dtype=np.uint8)
        found = detector.detect(RgbdFrame(rgb, depth.astype(np.uint16), dataset.intrinsics), heights)
        boxes: list[tuple[float, float, float, float]] = [
            (float(x), float(y), float(w), float(h)) for x, y, w, h in (d.bbox for d in found.shoes)]
        labels = [s.bbox for s in samples]
        labelled += len(labels)
        detected += len(boxes)
        merged += sum(sum(_inside(lab, box) >= 0.5 for lab in labels) >= 2 for box in boxes)
        pairs = sorted(((bbox_iou(lab, box), i, j) for i, lab in enumerate(labels) for j, box in enumerate(boxes)),
                       reverse=True)
        used_l: set[int] = set()
        used_d: set[int] = set()
        for iou, i, j in pairs:
            if iou < IOU:
                break
            if i not in used_l and j not in used_d:
                used_l.add(i)
                used_d.add(j)
        matched += len(used_l)
    if not labelled:
        return None
    precision = matched / detected if detected else 0.0
    recall = matched / labelled
    return {"ap50": precision * recall, "precision": precision, "recall": recall, "frames": frames,
            "labelled": labelled, "detected": detected, "missed": labelled - matched, "merged": merged,
            "extra": detected - matched}


__all__ = ["IOU", "evaluate_detection"]
