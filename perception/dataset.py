"""Labelled shoe keypoints in the COCO keypoints format (what CVAT and Label Studio export).

Layout of a dataset folder::

    annotations.json      COCO: images, annotations (category "shoe", keypoints [x, y, v] * 5), categories
    images/000000.jpg     colour frames
    depth/000000.png      optional 16-bit depth (mm), named by the image's "depth_file"

Visibility flags follow COCO: v = 2 labelled and visible, v = 1 labelled but hidden, v = 0 not
labelled. Only v = 2 counts as visible (the NED loss and eq. s1 use it). Keypoints are matched by the
names in the category's "keypoints" list, so an export in another order still loads. Optional
per-annotation "attributes" carry state, visible_side, shoe_type, in_box and the ground-truth yaw
and roll (deg) that ``cell perception eval`` compares against; a top-level "camera" carries the
intrinsics and world_T_camera of the frames.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from domain.perceived import KEYPOINT_NAMES
from domain.scene import SceneSnapshot, ShoeState, VisibleSide
from hal.messages import CameraIntrinsics
from hal.sim.render import ShoeLabel
from perception.provenance import DataOrigin

ANNOTATIONS = "annotations.json"


class DatasetError(ValueError):
    """A dataset folder or annotation file that cannot be used; the text names file, key and problem."""


@dataclass(frozen=True)
class KeypointSample:
    """One labelled shoe in one image."""

    image_path: Path
    depth_path: Path | None
    keypoints: NDArray[np.float64]  # 5 x 2 pixels, KEYPOINT_NAMES order
    visible: tuple[bool, ...]
    bbox: tuple[float, float, float, float]
    state: ShoeState | None = None
    visible_side: VisibleSide | None = None
    attributes: dict[str, Any] = field(default_factory=dict)
    image_id: int = 0


@dataclass
class CocoDataset:
    """Samples of a dataset folder plus the camera it was taken with (if recorded)."""

    root: Path
    samples: list[KeypointSample]
    intrinsics: CameraIntrinsics | None = None
    world_T_camera: NDArray[np.float64] | None = None
    table_z: float = 0.0

    def __len__(self) -> int:
        return len(self.samples)

    def __iter__(self) -> Iterator[KeypointSample]:
        return iter(self.samples)


def _yaw_roll_deg(label: ShoeLabel) -> tuple[float, float]:
    rot = np.array(label.pose.rotation)
    yaw = float(np.degrees(np.arctan2(rot[1, 0], rot[0, 0])))
    y_axis = rot[:, 1]
    # roll of a top-state shoe: elevation of its Y axis (0 when the sole lies flat)
    roll = float(np.degrees(np.arcsin(np.clip(y_axis[2], -1.0, 1.0))))
    return yaw, roll


class CocoWriter:
    """Writes rendered frames and their labels as a COCO keypoints dataset."""

    def __init__(self, root: str | Path, intrinsics: CameraIntrinsics, world_T_camera: NDArray[np.float64],
                 table_z: float = 0.0, origin: DataOrigin | None = None) -> None:
        self.root = Path(root)
        self.origin = origin
        """What made the frames (perception.provenance), recorded in the annotation file's info."""
        (self.root / "images").mkdir(parents=True, exist_ok=True)
        (self.root / "depth").mkdir(parents=True, exist_ok=True)
        self._images: list[dict[str, Any]] = []
        self._annotations: list[dict[str, Any]] = []
        self._camera = {"intrinsics": intrinsics.to_json(), "world_T_camera": np.asarray(world_T_camera).tolist(),
                        "table_z": table_z}

    def add(self, color: NDArray[np.uint8], depth: NDArray[np.uint16], labels: list[ShoeLabel],
            snapshot: SceneSnapshot | None = None) -> None:
        image_id = len(self._images)
        name = f"{image_id:06d}"
        cv2.imwrite(str(self.root / "images" / f"{name}.jpg"), color[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
        cv2.imwrite(str(self.root / "depth" / f"{name}.png"), depth)
        entry: dict[str, Any] = {"id": image_id, "file_name": f"images/{name}.jpg", "depth_file": f"depth/{name}.png",
                                 "width": int(color.shape[1]), "height": int(color.shape[0])}
        if snapshot is not None:
            entry["scene"] = snapshot.to_json()
        self._images.append(entry)
        for label in labels:
            if label.bbox[2] == 0:
                continue
            kps: list[float] = []
            for (x, y), v in zip(label.keypoints, label.visible, strict=True):
                kps += [float(x), float(y), 2 if v else 1]
            yaw, roll = _yaw_roll_deg(label)
            self._annotations.append({
                "id": len(self._annotations), "image_id": image_id, "category_id": 1,
                "bbox": [float(v) for v in label.bbox], "area": float(label.bbox[2] * label.bbox[3]),
                "iscrowd": 0, "keypoints": kps, "num_keypoints": int(sum(label.visible)),
                "attributes": {"state": str(label.state),
                               "visible_side": None if label.visible_side is None else str(label.visible_side),
                               "shoe_type": label.shoe_type, "in_box": label.in_box, "in_view": label.in_view,
                               "name": label.name, "yaw_deg": yaw, "roll_deg": roll}})

    def close(self) -> Path:
        info: dict[str, Any] = {"description": "shoepack synthetic shoe keypoints"}
        if self.origin is not None:
            info["origin"] = self.origin.to_json()
        doc = {"info": info, "camera": self._camera,
               "images": self._images, "annotations": self._annotations,
               "categories": [{"id": 1, "name": "shoe", "keypoints": list(KEYPOINT_NAMES), "skeleton": []}]}
        path = self.root / ANNOTATIONS
        path.write_text(json.dumps(doc))
        return path


def read_coco_json(path: Path) -> dict[str, Any]:
    """A COCO file's top-level object, with its images, annotations and categories lists; raises
    :class:`DatasetError` naming the file and what is wrong."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: not valid JSON: {exc}") from exc
    if not isinstance(doc, dict):
        raise DatasetError(f"{path}: expected a COCO object at the top, got {type(doc).__name__}")
    for key in ("images", "annotations", "categories"):
        if not isinstance(doc.get(key), list):
            raise DatasetError(f"{path}: key {key!r} must be a list")
    return dict(doc)


def load_coco(root: str | Path) -> CocoDataset:
    """Read a dataset folder; raises :class:`DatasetError` naming what is missing or malformed."""
    root = Path(root)
    path = root / ANNOTATIONS if root.is_dir() else root
    if not path.is_file():
        raise DatasetError(f"{path}: no COCO annotation file (expected {ANNOTATIONS} in the dataset folder)")
    base = path.parent
    doc = read_coco_json(path)
    shoe_cats = [c for c in doc["categories"] if c.get("name") == "shoe"]
    if not shoe_cats:
        raise DatasetError(f"{path}: categories: no category named 'shoe'")
    cat = shoe_cats[0]
    names = list(cat.get("keypoints", []))
    missing = [n for n in KEYPOINT_NAMES if n not in names]
    if missing:
        raise DatasetError(f"{path}: categories[shoe].keypoints lacks {missing} (has {names})")
    order = [names.index(n) for n in KEYPOINT_NAMES]
    images = {int(im["id"]): im for im in doc["images"]}
    samples: list[KeypointSample] = []
    for i, ann in enumerate(doc["annotations"]):
        if ann.get("category_id") != cat.get("id"):
            continue
        where = f"{path}: annotations[{i}]"
        im = images.get(int(ann.get("image_id", -1)))
        if im is None:
            raise DatasetError(f"{where}.image_id: no image with id {ann.get('image_id')!r}")
        raw = ann.get("keypoints")
        if not isinstance(raw, list) or len(raw) != 3 * len(names):
            raise DatasetError(f"{where}.keypoints: expected {3 * len(names)} numbers")
        arr = np.array(raw, float).reshape(-1, 3)[order]
        bbox = ann.get("bbox")
        if not isinstance(bbox, list) or len(bbox) != 4:
            raise DatasetError(f"{where}.bbox: expected [x, y, w, h]")
        attrs = dict(ann.get("attributes") or {})
        try:
            state = ShoeState(attrs["state"]) if attrs.get("state") else None
            side = VisibleSide(attrs["visible_side"]) if attrs.get("visible_side") else None
        except ValueError as exc:
            raise DatasetError(f"{where}.attributes: {exc}") from exc
        depth = im.get("depth_file")
        samples.append(KeypointSample(base / im["file_name"], base / depth if depth else None, arr[:, :2],
                                      tuple(bool(v == 2) for v in arr[:, 2]),
                                      tuple(float(v) for v in bbox), state, side, attrs,  # type: ignore[arg-type]
                                      int(im["id"])))
    cam = doc.get("camera") or {}
    intr = CameraIntrinsics.from_json(cam["intrinsics"]) if "intrinsics" in cam else None
    wtc = np.array(cam["world_T_camera"], float) if "world_T_camera" in cam else None
    return CocoDataset(base, samples, intr, wtc, float(cam.get("table_z", 0.0)))
