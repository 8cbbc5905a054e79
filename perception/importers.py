"""Real, hand-labelled frames in: the COCO keypoints exports of CVAT and Label Studio as a dataset folder.

A station's own camera frames, labelled in a labelling tool, are the path from the renderer to real
shoes: import the export, fine-tune on it (``cell perception train --data DIR --init WEIGHTS``) and
evaluate on a held-out import (``cell perception eval --data DIR``; RGB only: crops from the labelled
boxes, no detection score). Both tools write COCO keypoints, each its own way:

- **CVAT** ("COCO Keypoints 1.0", a skeleton label): a zip (or its unpacked folder) with
  ``annotations/person_keypoints_<subset>.json`` and the frames under ``images/<subset>/``. The
  skeleton is a category with its point names in ``keypoints``, one annotation per labelled shoe, a
  point flagged 2 (visible), 1 (occluded) or 0 (outside, not labelled), the label's attributes in
  ``attributes``.
- **Label Studio** (the COCO export of a project with ``KeyPointLabels``): a folder (or zip) with
  ``result.json`` and ``images/``. Each keypoint label is a category of its own, without point names;
  the export puts every keypoint of a task into one annotation, in the order of the labels'
  ``model_index``, flagged 2 or 0, its box the keypoints' extent; a ``RectangleLabels`` box of the
  shoe is a separate annotation. So one shoe per task, and the order must be given when it is not ours.

Either way the importer writes :mod:`perception.dataset`'s layout (``annotations.json`` with the
category ``shoe`` and :data:`domain.perceived.KEYPOINT_NAMES`, ``images/``), the tool's point names
mapped to ours by ``names`` (case and spaces ignored: ``Toe`` is ``toe``), and records what it came
from in ``info.source``. A shoe state given as a CVAT attribute ``state`` (top, side, bottom) is kept;
otherwise eq. s1 reads it from the flags, as for any COCO file.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import cv2

from domain.perceived import KEYPOINT_NAMES
from perception.dataset import ANNOTATIONS, DatasetError, read_coco_json

TOOLS = ("cvat", "label-studio")
BOX_MARGIN = 0.15
"""How far (of its extent) a box made from the keypoints is widened: toe and heel are the shoe's ends, but
its flanks reach past the outside and inside points."""


@dataclass(frozen=True)
class ImportSummary:
    """What an import wrote: the dataset's annotation file, frames and shoes, and what it skipped (and why)."""

    annotations: Path
    images: int
    shoes: int
    skipped: tuple[str, ...] = ()


def import_export(source: str | Path, out: str | Path, tool: str, names: Mapping[str, str] | Sequence[str] | None = None,
                  category: str | None = None) -> ImportSummary:
    """Import a labelling tool's COCO keypoints export (zip or folder) into the dataset folder ``out``.

    ``names``: the tool's point name for each of ours (``{"toe": "Toe", ...}``; default: the same names),
    or, for Label Studio, whose export carries no point names, the order of the five labels' ``model_index``
    written with our names (default: :data:`KEYPOINT_NAMES`' order). ``category``: CVAT's skeleton label (default:
    the one named shoe, or the export's only skeleton).
    Raises :class:`DatasetError` naming the file and what is wrong in it.
    """
    if tool not in TOOLS:
        raise DatasetError(f"unknown labelling tool {tool!r}; known: {', '.join(TOOLS)}")
    out = Path(out)
    if (out / ANNOTATIONS).exists():
        raise DatasetError(f"{out}: already holds a dataset ({ANNOTATIONS}); import into a new folder")
    with _unpacked(Path(source)) as root:
        if tool == "cvat":
            images, shoes, skipped = _read_cvat(root, _point_names(names), category)
        else:
            images, shoes, skipped = _read_label_studio(root, _label_order(names))
        return _write(out, Path(source), tool, images, shoes, skipped)


def _point_names(names: Mapping[str, str] | Sequence[str] | None) -> dict[str, str]:
    """Ours -> the tool's, with every one of ours present."""
    if names is None:
        return {n: n for n in KEYPOINT_NAMES}
    if not isinstance(names, Mapping):
        raise DatasetError("CVAT names its points: give the mapping ours=theirs (toe=Toe,...), not an order")
    unknown = sorted(set(names) - set(KEYPOINT_NAMES))
    if unknown:
        raise DatasetError(f"keypoint names {unknown} are not ours ({', '.join(KEYPOINT_NAMES)})")
    return {n: names.get(n, n) for n in KEYPOINT_NAMES}


def _label_order(names: Mapping[str, str] | Sequence[str] | None) -> list[str]:
    """The export's keypoint order (model_index 0..4) as our names."""
    order = list(KEYPOINT_NAMES) if names is None else list(names)
    if isinstance(names, Mapping) or sorted(order) != sorted(KEYPOINT_NAMES):
        raise DatasetError(f"Label Studio's export has no point names: give the five labels in model_index order, "
                           f"each of {', '.join(KEYPOINT_NAMES)} once (got {order})")
    return order


def _key(name: str) -> str:
    return "".join(name.lower().split()).replace("_", "")


@contextmanager
def _unpacked(source: Path) -> Iterator[Path]:
    if source.is_dir():
        yield source
        return
    if not source.is_file():
        raise DatasetError(f"{source}: no such export (a .zip or its unpacked folder)")
    if not zipfile.is_zipfile(source):
        raise DatasetError(f"{source}: not a zip archive (export as a zip, or pass the unpacked folder)")
    with tempfile.TemporaryDirectory(prefix="shoepack-import-") as tmp:
        with zipfile.ZipFile(source) as archive:
            for member in archive.namelist():
                if member.startswith("/") or ".." in PurePosixPath(member).parts:
                    raise DatasetError(f"{source}: member {member!r} points outside the archive")
            archive.extractall(tmp)
        yield Path(tmp)


@dataclass(frozen=True)
class _Shoe:
    image: Path
    keypoints: list[float]  # x, y, v per keypoint, in KEYPOINT_NAMES order
    bbox: list[float]
    attributes: dict[str, Any]


def _read_cvat(root: Path, names: dict[str, str], category: str | None,
               ) -> tuple[list[Path], list[_Shoe], list[str]]:
    files = sorted((root / "annotations").glob("person_keypoints_*.json"))
    if not files:
        raise DatasetError(f"{root}: no annotations/person_keypoints_<subset>.json (CVAT's COCO Keypoints export)")
    images: list[Path] = []
    shoes: list[_Shoe] = []
    skipped: list[str] = []
    for path in files:
        subset = path.stem.removeprefix("person_keypoints_")
        doc = read_coco_json(path)
        cats = [c for c in doc["categories"] if c.get("keypoints")]
        named = [c for c in cats if _key(str(c.get("name"))) == _key(category or "shoe")]
        cat = named[0] if named else cats[0] if category is None and len(cats) == 1 else None
        if cat is None:
            raise DatasetError(f"{path}: no skeleton category {category or 'shoe'!r} (has "
                               f"{[c.get('name') for c in cats]}; name it with --category)")
        theirs = [_key(str(n)) for n in cat["keypoints"]]
        missing = [ours for ours, t in names.items() if _key(t) not in theirs]
        if missing:
            raise DatasetError(f"{path}: category {cat.get('name')!r} has points {cat['keypoints']}, none for "
                               f"{missing} (map them with ours=theirs)")
        order = [theirs.index(_key(names[n])) for n in KEYPOINT_NAMES]
        frames = {int(im["id"]): root / "images" / subset / str(im["file_name"]) for im in doc["images"]}
        images += frames.values()
        for i, ann in enumerate(doc["annotations"]):
            if ann.get("category_id") != cat.get("id"):
                continue
            where = f"{path}: annotations[{i}]"
            image = frames.get(int(ann.get("image_id", -1)))
            if image is None:
                raise DatasetError(f"{where}.image_id: no image with id {ann.get('image_id')!r}")
            points = _triples(ann.get("keypoints"), len(theirs), where)
            attributes = {k: v for k, v in (ann.get("attributes") or {}).items() if k in ("state", "visible_side",
                                                                                         "shoe_type", "in_box")}
            keypoints = [value for j in order for value in points[j]]
            shoes.append(_Shoe(image, keypoints, _box(ann.get("bbox"), keypoints, where), attributes))
    return images, shoes, skipped


def _read_label_studio(root: Path, order: list[str]) -> tuple[list[Path], list[_Shoe], list[str]]:
    path = root / "result.json"
    if not path.is_file():
        raise DatasetError(f"{root}: no result.json (Label Studio's COCO export)")
    doc = read_coco_json(path)
    frames = {int(im["id"]): _label_studio_image(root, str(im["file_name"])) for im in doc["images"]}
    boxes: dict[int, list[list[float]]] = {}
    points: list[tuple[int, list[list[float]], str]] = []
    for i, ann in enumerate(doc["annotations"]):
        where = f"{path}: annotations[{i}]"
        image_id = int(ann.get("image_id", -1))
        if image_id not in frames:
            raise DatasetError(f"{where}.image_id: no image with id {ann.get('image_id')!r}")
        if "keypoints" in ann:
            points.append((image_id, _triples(ann["keypoints"], len(order), where), where))
        elif isinstance(ann.get("bbox"), list) and len(ann["bbox"]) == 4:
            boxes.setdefault(image_id, []).append([float(v) for v in ann["bbox"]])
    shoes: list[_Shoe] = []
    skipped: list[str] = []
    for image_id, triples, where in points:
        keypoints = [value for n in KEYPOINT_NAMES for value in triples[order.index(n)]]
        if not any(keypoints[3 * k + 2] for k in range(len(KEYPOINT_NAMES))):
            skipped.append(f"{where}: no keypoint labelled")
            continue
        found = boxes.get(image_id, [])
        box = found[0] if len(found) == 1 else None  # the shoe's rectangle, when the task has exactly one
        shoes.append(_Shoe(frames[image_id], keypoints, _box(box, keypoints, where), {}))
    return list(frames.values()), shoes, skipped


def _label_studio_image(root: Path, file_name: str) -> Path:
    """Label Studio writes the image's path as it found it: ``images/x.jpg``, a Windows path, or a URL-ish path."""
    name = PurePosixPath(file_name.replace("\\", "/")).name
    for candidate in (root / file_name.replace("\\", "/"), root / "images" / name):
        if candidate.is_file():
            return candidate
    return root / "images" / name


def _triples(raw: Any, count: int, where: str) -> list[list[float]]:
    if not isinstance(raw, list) or len(raw) != 3 * count:
        raise DatasetError(f"{where}.keypoints: expected {3 * count} numbers (x, y, v for {count} points)")
    try:
        values = [float(v) for v in raw]
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{where}.keypoints: {exc}") from exc
    triples = [values[3 * k:3 * k + 3] for k in range(count)]
    for t in triples:
        if t[2] not in (0.0, 1.0, 2.0):
            raise DatasetError(f"{where}.keypoints: visibility flag {t[2]:g} is not 0, 1 or 2")
        if t[2] == 0.0:
            t[0] = t[1] = 0.0
    return triples


def _box(raw: Any, keypoints: list[float], where: str) -> list[float]:
    """The labelled box if it has an area, else the labelled keypoints' extent widened by BOX_MARGIN."""
    if isinstance(raw, list) and len(raw) == 4 and float(raw[2]) > 1 and float(raw[3]) > 1:
        return [float(v) for v in raw]
    xy = [(keypoints[3 * k], keypoints[3 * k + 1]) for k in range(len(KEYPOINT_NAMES)) if keypoints[3 * k + 2] > 0]
    if len(xy) < 2:
        raise DatasetError(f"{where}: no box and fewer than two labelled keypoints to make one from")
    xs, ys = [p[0] for p in xy], [p[1] for p in xy]
    w, h = max(xs) - min(xs), max(ys) - min(ys)
    pad = BOX_MARGIN * max(w, h)
    return [min(xs) - pad, min(ys) - pad, w + 2 * pad, h + 2 * pad]


def _write(out: Path, source: Path, tool: str, images: list[Path], shoes: list[_Shoe],
           skipped: list[str]) -> ImportSummary:
    if not shoes:
        raise DatasetError(f"{source}: no labelled shoe in the export")
    (out / "images").mkdir(parents=True, exist_ok=True)
    entries: list[dict[str, Any]] = []
    ids: dict[Path, int] = {}
    for image in dict.fromkeys(images):  # in the export's order, each once
        if not any(s.image == image for s in shoes):
            continue
        if not image.is_file():
            raise DatasetError(f"{source}: the export lacks the frame {image.name} (export with images)")
        picture = cv2.imread(str(image), cv2.IMREAD_COLOR)
        if picture is None:
            raise DatasetError(f"{image}: cannot read the frame")
        ids[image] = len(entries)
        name = f"images/{len(entries):06d}{image.suffix.lower()}"
        shutil.copyfile(image, out / name)
        entries.append({"id": ids[image], "file_name": name, "width": int(picture.shape[1]),
                        "height": int(picture.shape[0]), "source_file": image.name})
    annotations = [{"id": i, "image_id": ids[s.image], "category_id": 1, "keypoints": s.keypoints, "bbox": s.bbox,
                    "area": s.bbox[2] * s.bbox[3], "iscrowd": 0,
                    "num_keypoints": sum(1 for k in range(len(KEYPOINT_NAMES)) if s.keypoints[3 * k + 2] == 2),
                    "attributes": s.attributes} for i, s in enumerate(shoes)]
    info = {"description": f"shoe keypoints imported from a {tool} export",
            "source": {"tool": tool, "file": source.name, "sha256": _digest(source)}}
    doc = {"info": info, "images": entries, "annotations": annotations,
           "categories": [{"id": 1, "name": "shoe", "keypoints": list(KEYPOINT_NAMES), "skeleton": []}]}
    path = out / ANNOTATIONS
    path.write_text(json.dumps(doc))
    return ImportSummary(path, len(entries), len(annotations), tuple(skipped))


def _digest(source: Path) -> str | None:
    if not source.is_file():
        return None  # an unpacked folder: no one file to name
    digest = hashlib.sha256()
    with source.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
