"""CVAT and Label Studio COCO keypoints exports, in those tools' exact layouts, import, train and evaluate."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cell.cli import main
from domain.perceived import KEYPOINT_NAMES
from perception.dataset import DatasetError, load_coco
from perception.evaluate import evaluate_dataset
from perception.importers import import_export
from perception.network import NetConfig
from perception.synth import write_dataset
from perception.train import TrainConfig, train

CVAT_POINTS = ["Heel", "Toe tip", "Collar", "Outer side", "Inner side"]
"""How a labeller might name the skeleton's points in CVAT, in the order they drew them."""
OURS_FOR_CVAT = {"toe": "Toe tip", "topline": "Collar", "outside": "Outer side", "inside": "Inner side"}
"""The mapping a user gives (heel matches as it is: case is ignored)."""
LABEL_STUDIO_ORDER = ["heel", "toe", "topline", "inside", "outside"]
"""The labels' model_index order in a Label Studio project's config (0..4)."""


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three renderer frames (two shoes each) standing in for a station's real, hand-labelled frames."""
    root = tmp_path_factory.mktemp("rendered")
    write_dataset(root, 3, seed=61)
    return root


def _ours(rendered: Path) -> dict[str, Any]:
    return json.loads((rendered / "annotations.json").read_text())


def _cvat_export(rendered: Path, zip_path: Path) -> Path:
    """The zip CVAT writes for "COCO Keypoints 1.0" (subset "default"), from the rendered frames."""
    doc = _ours(rendered)
    theirs = {**{n: n for n in KEYPOINT_NAMES}, **OURS_FOR_CVAT}
    order = [KEYPOINT_NAMES.index(next(o for o, t in theirs.items() if t.lower() == name.lower()))
             for name in CVAT_POINTS]
    images, annotations = [], []
    with zipfile.ZipFile(zip_path, "w") as archive:
        for im in doc["images"]:
            name = f"frame_{im['id']:06d}.jpg"
            archive.write(rendered / im["file_name"], f"images/default/{name}")
            images.append({"id": im["id"] + 1, "width": im["width"], "height": im["height"], "file_name": name,
                           "license": 0, "flickr_url": "", "coco_url": "", "date_captured": 0})
        for ann in doc["annotations"]:
            kp = np.array(ann["keypoints"]).reshape(5, 3)[order]
            annotations.append({"id": ann["id"] + 1, "image_id": ann["image_id"] + 1, "category_id": 1,
                                "segmentation": [], "area": ann["area"], "bbox": ann["bbox"], "iscrowd": 0,
                                "attributes": {"occluded": False, "keyframe": False,
                                               "state": ann["attributes"]["state"]},
                                "keypoints": kp.ravel().tolist(), "num_keypoints": int((kp[:, 2] == 2).sum())})
        cvat = {"licenses": [{"name": "", "id": 0, "url": ""}],
                "info": {"contributor": "", "date_created": "", "description": "", "url": "", "version": "",
                         "year": ""},
                "categories": [{"id": 1, "name": "shoe", "supercategory": "", "keypoints": CVAT_POINTS,
                                "skeleton": [[1, 3], [2, 4], [2, 5]]}],
                "images": images, "annotations": annotations}
        archive.writestr("annotations/person_keypoints_default.json", json.dumps(cvat))
    return zip_path


def _label_studio_export(rendered: Path, folder: Path) -> Path:
    """The folder Label Studio's COCO export writes (result.json, images/), one shoe per task: each frame is
    uploaded once per shoe, each task has the shoe's rectangle and its five keypoints (hidden ones unlabelled)."""
    doc = _ours(rendered)
    (folder / "images").mkdir(parents=True)
    labels = sorted([*KEYPOINT_NAMES, "shoe"])
    cat = {name: i for i, name in enumerate(labels)}
    images, annotations = [], []
    for task, ann in enumerate(doc["annotations"]):
        im = doc["images"][ann["image_id"]]
        name = f"images/{task:08x}-frame{ann['image_id']}.jpg"
        shutil.copyfile(rendered / im["file_name"], folder / name)
        images.append({"width": im["width"], "height": im["height"], "id": task, "file_name": name})
        annotations.append({"id": len(annotations), "image_id": task, "category_id": cat["shoe"], "segmentation": [],
                            "bbox": [int(v) for v in ann["bbox"]], "ignore": 0, "iscrowd": 0,
                            "area": int(ann["bbox"][2]) * int(ann["bbox"][3])})
        ours = np.array(ann["keypoints"]).reshape(5, 3)
        keypoints: list[int] = []
        for label in LABEL_STUDIO_ORDER:
            x, y, v = ours[KEYPOINT_NAMES.index(label)]
            keypoints += [int(round(x)), int(round(y)), 2] if v == 2 else [0, 0, 0]
        annotations.append({"id": len(annotations), "image_id": task, "category_id": cat[LABEL_STUDIO_ORDER[0]],
                            "keypoints": keypoints, "num_keypoints": sum(1 for v in keypoints[2::3] if v),
                            "bbox": [0, 0, 0, 0], "iscrowd": 0})
    result = {"images": images, "categories": [{"id": i, "name": n} for n, i in cat.items()],
              "annotations": annotations,
              "info": {"year": 2026, "version": "1.0", "description": "", "contributor": "Label Studio", "url": "",
                       "date_created": "2026-12-25 10:00:00"}}
    (folder / "result.json").write_text(json.dumps(result))
    return folder


def test_a_cvat_export_imports_with_its_own_point_names_and_order(rendered: Path, tmp_path: Path) -> None:
    export = _cvat_export(rendered, tmp_path / "task_1-coco keypoints 1.0.zip")
    summary = import_export(export, tmp_path / "real", "cvat", OURS_FOR_CVAT)
    assert (summary.images, summary.shoes) == (3, 6) and not summary.skipped
    before, after = load_coco(rendered), load_coco(tmp_path / "real")
    assert len(after) == len(before)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_allclose(b.keypoints, a.keypoints)
        assert b.visible == a.visible and b.state is a.state and b.depth_path is None and b.image_path.is_file()
    info = json.loads(summary.annotations.read_text())["info"]["source"]
    assert info["tool"] == "cvat" and info["file"] == export.name and len(info["sha256"]) == 64


def test_a_label_studio_export_imports_in_its_model_index_order(rendered: Path, tmp_path: Path) -> None:
    export = _label_studio_export(rendered, tmp_path / "project-1-at-2026-12-25")
    summary = import_export(export, tmp_path / "real", "label-studio", LABEL_STUDIO_ORDER)
    assert (summary.images, summary.shoes) == (6, 6)
    before, after = load_coco(rendered), load_coco(tmp_path / "real")
    for a, b in zip(before, after, strict=True):
        seen = np.array(a.visible)
        np.testing.assert_allclose(b.keypoints[seen], a.keypoints[seen], atol=0.5)  # Label Studio rounds to pixels
        assert b.visible == a.visible
        assert b.bbox == tuple(float(int(v)) for v in a.bbox)  # the shoe's rectangle, not the keypoints' extent


@pytest.mark.slow
def test_an_imported_export_trains_and_evaluates(rendered: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """The path from real images: import (the command line), fine-tune, evaluate; RGB only, so crops come from
    the labelled boxes and there is no detection score."""
    export = _cvat_export(rendered, tmp_path / "export.zip")
    keypoints = ",".join(f"{o}={t}" for o, t in OURS_FOR_CVAT.items())
    assert main(["perception", "import", str(export), "--from", "cvat", "--out", str(tmp_path / "real"),
                 "--keypoints", keypoints]) == 0
    assert "6 shoes in 3 frames" in capsys.readouterr().out
    cfg = TrainConfig(epochs=2, batch_size=4, seed=0, val_fraction=0.0, strong_augmentation=False,
                      net=NetConfig(widths=(8, 12, 16, 16, 16)))
    result = train(tmp_path / "real", tmp_path / "w.pt", cfg, progress=False, log=lambda _: None)
    assert len(result["history"]) == 2 and all(np.isfinite(h["loss"]) for h in result["history"])
    report = evaluate_dataset(tmp_path / "real", tmp_path / "w.pt")
    assert report["n_shoes"] == 6 and np.isfinite(report["keypoint_error"]) and report["detection"] is None


def test_bad_exports_are_refused_with_what_is_wrong(rendered: Path, tmp_path: Path) -> None:
    export = _cvat_export(rendered, tmp_path / "export.zip")
    with pytest.raises(DatasetError, match="unknown labelling tool 'labelbox'"):
        import_export(export, tmp_path / "a", "labelbox")
    with pytest.raises(DatasetError, match="no such export"):
        import_export(tmp_path / "missing.zip", tmp_path / "a", "cvat")
    with pytest.raises(DatasetError, match=r"none for \['toe', 'topline', 'outside', 'inside'\]"):
        import_export(export, tmp_path / "a", "cvat")  # its points are named otherwise: map them
    with pytest.raises(DatasetError, match="no skeleton category 'boot'"):
        import_export(export, tmp_path / "a", "cvat", OURS_FOR_CVAT, category="boot")
    with pytest.raises(DatasetError, match=r"no result\.json"):
        import_export(export, tmp_path / "a", "label-studio")
    with pytest.raises(DatasetError, match="model_index order"):
        import_export(_label_studio_export(rendered, tmp_path / "ls"), tmp_path / "a", "label-studio", ["toe", "heel"])
    evil = tmp_path / "evil.zip"
    with zipfile.ZipFile(evil, "w") as archive:
        archive.writestr("../outside.json", "{}")
    with pytest.raises(DatasetError, match="points outside the archive"):
        import_export(evil, tmp_path / "a", "cvat")
    import_export(export, tmp_path / "b", "cvat", OURS_FOR_CVAT)
    with pytest.raises(DatasetError, match="already holds a dataset"):
        import_export(export, tmp_path / "b", "cvat", OURS_FOR_CVAT)
