"""The paper's perception metrics on a labelled held-out set, beside the paper's numbers.

As in the paper, KeypointNet is scored on each labelled shoe's crop (from its labelled bbox):

- keypoint_error: mean distance between predicted and labelled keypoints, over keypoints labelled
  visible, divided by the labelled toe-heel distance of that shoe (dimensionless; paper 0.01774);
- state_precision: per state, the share of shoes predicted in that state (eq. s1 on the predicted
  confidences) that are in it (paper 0.9565 / 0.9722 / 1.0);
- yaw_error_deg, roll_error_deg: mean absolute error over shoes in the top state; yaw from the
  deprojected toe and heel (eq. 5), roll from the depth along the line between the two side
  keypoints (:func:`perception.geometry.top_roll`; paper 1.09 / 4.26);
- fps: KeypointNet inference on one crop at a time on this machine (paper: 36 on an RTX 3080).

Also reported: state accuracy, inside/outside accuracy of side-state shoes, per-type breakdown.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from domain.scene import ShoeState, VisibleSide
from perception.crop import apply_matrix, invert_matrix, shoe_crop_matrix, warp
from perception.dataset import CocoDataset, KeypointSample, load_coco
from perception.deproject import HeightMapper, intersect_plane_z
from perception.detection_eval import evaluate_detection
from perception.geometry import (
    HEEL,
    INSIDE,
    OUTSIDE,
    TOE,
    TOPLINE,
    VISIBILITY_THRESHOLD,
    classify_state,
    grasp_yaw,
    top_roll,
)
from perception.network import update_weights_extra
from perception.pipeline import KeypointModel, local_height
from perception.provenance import DataOrigin, check_unseen, dataset_origin, seen_origins, weights_provenance
from perception.synth import write_dataset
from perception.train import by_image, height_mapper, read_labelled_frame

PAPER: dict[str, Any] = {"keypoint_error": 0.01774, "state_precision": {"top": 0.9565, "side": 0.9722, "bottom": 1.0},
                         "yaw_error_deg": 1.0921, "roll_error_deg": 4.2632, "fps": 36.0}


def _gt_state(s: KeypointSample) -> tuple[ShoeState, VisibleSide | None]:
    if s.state is not None:
        return s.state, s.visible_side
    state, side, _ = classify_state(np.array(s.visible, float))
    return state, side


def _wrap_deg(a: float) -> float:
    return abs((a + 180.0) % 360.0 - 180.0)


def _measure_fps(model: KeypointModel, crop: NDArray[np.uint8], runs: int = 40) -> float:
    batch = crop[None]
    for _ in range(5):
        model(batch)
    t = time.perf_counter()
    for _ in range(runs):
        model(batch)
    return runs / (time.perf_counter() - t)


def evaluate(dataset: CocoDataset, model: KeypointModel,
             threshold: float | list[float] | None = None) -> dict[str, Any]:
    """Metrics of ``model`` on every labelled shoe of ``dataset`` (threshold: the model's calibrated one)."""
    threshold = model.threshold if threshold is None else threshold
    if not len(dataset):
        raise ValueError(f"{dataset.root}: no labelled shoes to evaluate")
    mapper = height_mapper(dataset)
    kp_err: list[float] = []
    pred_states: list[ShoeState] = []
    gt_states: list[ShoeState] = []
    side_ok: list[bool] = []
    yaw_err: list[float] = []
    roll_err: list[float] = []
    per_type: dict[str, list[bool]] = {}
    per_place: dict[str, list[bool]] = {}
    confidences: list[NDArray[np.float64]] = []
    keypoints: list[NDArray[np.float64]] = []
    gt_sides: list[VisibleSide | None] = []
    gt_visible: list[tuple[bool, ...]] = []
    first_crop: NDArray[np.uint8] | None = None
    for samples in by_image(dataset.samples):
        color, heights, masks = read_labelled_frame(samples, dataset, mapper)
        mats = [shoe_crop_matrix(mk, s.bbox, model.size) for mk, s in zip(masks, samples, strict=True)]
        crops = np.stack([warp(color, m, model.size) for m in mats])
        if first_crop is None:
            first_crop = crops[0]
        kp_crop, conf = model(crops)
        for s, m, kpc, c in zip(samples, mats, kp_crop, conf, strict=True):
            kp = apply_matrix(invert_matrix(m), kpc)
            gt = s.keypoints
            scale = float(np.linalg.norm(gt[TOE] - gt[HEEL]))
            vis = np.array(s.visible)
            if scale > 0 and vis.any():
                kp_err.extend((np.linalg.norm(kp[vis] - gt[vis], axis=1) / scale).tolist())
            state, side, _ = classify_state(c, threshold, kp)
            g_state, g_side = _gt_state(s)
            pred_states.append(state)
            gt_states.append(g_state)
            confidences.append(np.asarray(c, float))
            keypoints.append(kp)
            gt_sides.append(g_side)
            gt_visible.append(s.visible)
            per_type.setdefault(str(s.attributes.get("shoe_type", "?")), []).append(state == g_state)
            where = "box" if s.attributes.get("in_box") else "table"
            per_place.setdefault(where, []).append(state == g_state and (g_side is None or side == g_side))
            if g_state is ShoeState.SIDE and state is ShoeState.SIDE:
                side_ok.append(side == g_side)
            if g_state is ShoeState.TOP and heights is not None and mapper is not None:
                yr = _yaw_roll(kp, heights, s, mapper)
                if yr is not None:
                    if "yaw_deg" in s.attributes:
                        yaw_err.append(_wrap_deg(yr[0] - float(s.attributes["yaw_deg"])))
                    if "roll_deg" in s.attributes and yr[1] is not None:
                        roll_err.append(abs(yr[1] - float(s.attributes["roll_deg"])))
    precision: dict[str, float | None] = {}
    recall: dict[str, float | None] = {}
    for st in ShoeState:
        pred_n = sum(p is st for p in pred_states)
        gt_n = sum(g is st for g in gt_states)
        tp = sum(p is st and g is st for p, g in zip(pred_states, gt_states, strict=True))
        precision[str(st)] = tp / pred_n if pred_n else None
        recall[str(st)] = tp / gt_n if gt_n else None
    assert first_crop is not None
    return {
        "keypoint_error": float(np.mean(kp_err)) if kp_err else None,
        "state_precision": precision,
        "yaw_error_deg": float(np.mean(yaw_err)) if yaw_err else None,
        "roll_error_deg": float(np.mean(roll_err)) if roll_err else None,
        "fps": _measure_fps(model, first_crop),
        "state_recall": recall,
        "state_accuracy": float(np.mean([p is g for p, g in zip(pred_states, gt_states, strict=True)])),
        "visible_side_accuracy": float(np.mean(side_ok)) if side_ok else None,
        "state_accuracy_by_type": {k: float(np.mean(v)) for k, v in sorted(per_type.items())},
        "state_and_side_accuracy_by_place": {k: float(np.mean(v)) for k, v in sorted(per_place.items())},
        "n_shoes": len(gt_states), "n_top": sum(g is ShoeState.TOP for g in gt_states),
        "threshold": threshold, "paper": PAPER,
        "_confidences": confidences, "_keypoints": keypoints, "_gt": list(zip(gt_states, gt_sides, strict=True)), "_visible": gt_visible,
    }


def best_threshold(confidences: list[NDArray[np.float64]], truth: list[tuple[ShoeState, VisibleSide | None]],
                   visible: list[tuple[bool, ...]], rounds: int = 3, candidates: int = 48,
                   keypoints: list[NDArray[np.float64]] | None = None) -> tuple[list[float], float]:
    """Per-keypoint visibility thresholds and the share of shoes whose state and visible side then come
    out right.

    Start: midway between the median confidence where the keypoint is labelled visible and where it is
    labelled hidden (half the visible median if it is never hidden). Then, because eq. s1 decides from
    the topline, outside and inside maps together (the weakest relative to its threshold), each of those
    three thresholds in turn, and the outside and inside ones together (a top-state shoe needs both
    lowered at once), is moved to the quantile of the confidences that gets the most shoes right, for a
    few rounds (a midpoint per map alone ignores how the maps compete).
    """
    conf = np.array(confidences)
    vis = np.array(visible, bool)
    thresholds = []
    for k in range(conf.shape[1]):
        seen, hidden = conf[vis[:, k], k], conf[~vis[:, k], k]
        if len(seen) and len(hidden):
            thresholds.append(float((np.median(seen) + np.median(hidden)) / 2))
        elif len(seen):
            thresholds.append(float(np.median(seen) / 2))
        else:
            thresholds.append(VISIBILITY_THRESHOLD)

    def accuracy(thr: list[float]) -> float:
        t = np.array(thr)
        kps = keypoints if keypoints is not None else [None] * len(confidences)
        return float(np.mean([classify_state(c, t, k)[:2] == g
                              for c, g, k in zip(confidences, truth, kps, strict=True)]))

    best = accuracy(thresholds)
    for _ in range(rounds):
        improved = False
        for keys in ((TOPLINE,), (OUTSIDE,), (INSIDE,), (OUTSIDE, INSIDE)):
            pooled = conf[:, list(keys)].reshape(-1)
            for cand in np.unique(np.quantile(pooled, np.linspace(0.02, 0.98, candidates))):
                trial = list(thresholds)
                for k in keys:
                    trial[k] = float(cand)
                score = accuracy(trial)
                if score > best + 1e-12:
                    best, thresholds, improved = score, trial, True
        if not improved:
            break
    return thresholds, best


def calibrate(data: str | Path | Sequence[str | Path], weights: str | Path) -> dict[str, Any]:
    """Choose the visibility threshold on held-out labelled sets (pooled) and store it in the weights file."""
    folders = [data] if isinstance(data, (str, Path)) else list(data)
    model = KeypointModel(weights)
    for folder in folders:  # a threshold is chosen on held-out frames, not on the training set
        origin = dataset_origin(folder)
        if origin is not None and any(origin.overlaps(seen) for _, seen in seen_origins(
                {"provenance": model.net.extra.get("provenance")})):
            raise ValueError(f"{folder} ({origin.describe()}) is training data of these weights: calibrate on "
                             "held-out frames")
    pooled: dict[str, list[Any]] = {"_confidences": [], "_gt": [], "_visible": [], "_keypoints": []}
    for folder in folders:
        report = evaluate(load_coco(folder), model, VISIBILITY_THRESHOLD)
        for key, values in pooled.items():
            values += report[key]
    threshold, accuracy = best_threshold(pooled["_confidences"], pooled["_gt"], pooled["_visible"],
                                         keypoints=pooled["_keypoints"])
    update_weights_extra(weights, threshold=threshold, threshold_data=[str(f) for f in folders],
                         threshold_accuracy=accuracy, threshold_provenance=weights_provenance(
                             [str(f) for f in folders], [dataset_origin(f) for f in folders]))
    return {"threshold": threshold, "state_and_side_accuracy": accuracy}


def _yaw_roll(kp: NDArray[np.float64], heights: NDArray[np.float64], s: KeypointSample,
              mapper: HeightMapper) -> tuple[float, float | None] | None:
    """Yaw (deg, eq. 5) and roll (deg) of a top-state shoe from predicted keypoints and depth."""
    x, y, w, h = (int(round(v)) for v in s.bbox)
    mask = np.zeros(heights.shape, bool)
    mask[max(y, 0):y + h, max(x, 0):x + w] = True
    mask &= np.nan_to_num(heights, nan=0.0) > 0.012
    hs = np.array([local_height(heights, mask, p) for p in kp])
    if not np.isfinite(hs[[TOE, HEEL]]).all():
        return None
    pts = intersect_plane_z(kp, mapper.table_z + np.nan_to_num(hs, nan=0.0), mapper.intrinsics,
                            mapper.world_T_camera)
    yaw = math.degrees(grasp_yaw(pts[HEEL], pts[TOE]))
    # roll: samples of the upper's surface along the line between the side keypoints (15-85 % of the
    # way), the lowest 40 % (the collar opening) left out, then the robust slope of eq. top_roll
    line = kp[OUTSIDE][None] + np.linspace(0.15, 0.85, 15)[:, None] * (kp[INSIDE] - kp[OUTSIDE])[None]
    hh = np.array([local_height(heights, mask, p, radius=2) for p in line])
    ok = np.isfinite(hh)
    if ok.sum() < 6:
        return yaw, None
    keep = ok & (hh >= np.percentile(hh[ok], 40))
    pp = intersect_plane_z(line[keep], mapper.table_z + hh[keep], mapper.intrinsics, mapper.world_T_camera)
    left = np.array([-math.sin(math.radians(yaw)), math.cos(math.radians(yaw))])
    try:
        return yaw, math.degrees(top_roll(pp[:, :2] @ left, hh[keep]))
    except ValueError:
        return yaw, None


def evaluate_dataset(data: str | Path, weights: str | Path | None = None,
                     threshold: float | None = None) -> dict[str, Any]:
    model = KeypointModel(weights)
    check_unseen(model.net.extra, dataset_origin(data), str(data))
    dataset = load_coco(data)
    report = evaluate(dataset, model, threshold)
    report["detection"] = evaluate_detection(dataset)
    report["data"] = str(data)
    return _public(report)


def _public(report: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in report.items() if not k.startswith("_")}


def evaluate_synthetic(n: int, seed: int = 7, weights: str | Path | None = None,
                       threshold: float | None = None) -> dict[str, Any]:
    """Render ``n`` fresh frames and evaluate on them; ValueError if ``seed`` made data the weights saw."""
    model = KeypointModel(weights)
    check_unseen(model.net.extra, DataOrigin("synth", seed), f"synthetic seed {seed}")
    with tempfile.TemporaryDirectory(prefix="shoepack-eval-") as tmp:
        write_dataset(tmp, n, seed)
        dataset = load_coco(tmp)
        report = evaluate(dataset, model, threshold)
        report["detection"] = evaluate_detection(dataset)
    report["data"] = f"synthetic:{n}:seed={seed}"
    return _public(report)


def _fmt(v: object) -> str:
    return "n/a" if v is None else (f"{v:.4f}" if isinstance(v, float) else str(v))


def format_report(r: dict[str, Any]) -> str:
    """A table of the metrics beside the paper's numbers."""
    p = r["paper"]
    rows = [("keypoint_error (/ toe-heel)", r["keypoint_error"], p["keypoint_error"])]
    for st in ("top", "side", "bottom"):
        rows.append((f"state_precision.{st}", r["state_precision"][st], p["state_precision"][st]))
    rows += [("yaw_error_deg (top)", r["yaw_error_deg"], p["yaw_error_deg"]),
             ("roll_error_deg (top)", r["roll_error_deg"], p["roll_error_deg"]),
             ("fps (one crop, this CPU; paper RTX 3080)", r["fps"], p["fps"])]
    lines = [f"{'metric':44s} {'ours':>10s} {'paper':>10s}"]
    lines += [f"{name:44s} {_fmt(ours):>10s} {_fmt(paper):>10s}" for name, ours, paper in rows]
    lines.append(f"state accuracy {_fmt(r['state_accuracy'])}, inside/outside accuracy "
                 f"{_fmt(r['visible_side_accuracy'])}, by type {r['state_accuracy_by_type']}")
    by_place = ", ".join(f"{k} {v:.3f}" for k, v in r.get("state_and_side_accuracy_by_place", {}).items())
    lines.append(f"state and visible side right, by place: {by_place}")
    det = r.get("detection")
    if det is not None:
        lines.append(f"detection (perception/detection_eval.py): AP50 {det['ap50']:.3f} (precision "
                     f"{det['precision']:.3f}, recall {det['recall']:.3f}); of {det['labelled']} shoes {det['missed']} "
                     f"missed, {det['merged']} detections holding two or more, {det['extra']} extra")
    lines.append(f"{r['n_shoes']} shoes ({r['n_top']} in the top state) from {r.get('data', '?')}")
    return "\n".join(lines)
