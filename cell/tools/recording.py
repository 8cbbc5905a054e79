"""The vocabulary of a ``cell run --record run.mcap`` recording, shared by its writer and its reader.

Topic names, JSON schema names, and the JSON form of a :class:`domain.perceived.Perception` and of a
decided :class:`behaviours.decisions.Step`: :mod:`cell.tools.mcap_recorder` writes them,
:mod:`cell.tools.replay` reads them back. docs/recording.md documents every topic and field.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from behaviours import decisions
from behaviours.world_model import PackParams
from domain.perceived import KEYPOINT_NAMES, PerceivedBox, PerceivedShoe, Perception
from domain.scene import ShoeState, VisibleSide

CAMERA_IMAGE = "/camera/image"
"""foxglove.CompressedImage, PNG: the colour frame perception read, lossless so a replay sees the same pixels."""
CAMERA_DEPTH = "/camera/depth"
"""foxglove.RawImage, 16UC1 (millimetres, 0 = no reading), aligned with the colour frame."""
CAMERA_CALIBRATION = "/camera/calibration"
"""foxglove.CameraCalibration of the frame (pinhole, no distortion)."""
PERCEPTION_ANNOTATIONS = "/perception/annotations"
"""foxglove.ImageAnnotations: keypoints (filled = visible, ring = hidden), states, box keypoints, problems."""
PERCEPTION_RESULT = "/perception/result"
"""JSON ``shoepack.perception/1``: the structured perception and the tree's decision on it."""
ARM_JOINT_STATES = "/arm/joint_states"
"""foxglove.JointStates of the arm, sampled while recording."""
ARM_STATE = "/arm/state"
"""JSON ``shoepack.arm_state/1``: the same samples with the arm's mode (the HAL's payload)."""
TRANSFORMS = "/tf"
"""foxglove.FrameTransforms: base -> flange -> tcp (forward kinematics), base -> camera."""
TREE_STATUS = "/tree/status"
"""JSON ``shoepack.tree_status/1``: every node's status, on changes (throttled) and after each skill."""
TREE_PARAMS = "/tree/params"
"""JSON ``shoepack.pack_params/1``: the parameters the tree decided with, once per pair."""
PACKML_STATE = "/packml/state"
"""JSON ``shoepack.packml_transition/1``: each state change of the cell."""
SKILL_PLAN = "/skills/plan"
"""JSON ``shoepack.skill_plan/1``: each checked plan a skill is about to execute (skills.plan.MotionPlan.to_json)."""
SKILL_STEP = "/skills/step"
"""JSON ``shoepack.skill_step/1``: each skill that ended, with its result."""
PAIR_SUMMARY = "/pair/summary"
"""JSON ``shoepack.pair_summary/1``: the pair's summary (``cell run --json``'s object)."""
CELL_INFO = "/cell/info"
"""JSON ``shoepack.cell_info/1``: the station recorded (description, perception mode, weights)."""

FRAME_TOPICS: tuple[str, ...] = (CAMERA_IMAGE, CAMERA_DEPTH, CAMERA_CALIBRATION, PERCEPTION_RESULT)
"""What a replay needs of every perception; they share one log time per frame."""

PERCEPTION_SCHEMA = "shoepack.perception/1"
PARAMS_SCHEMA = "shoepack.pack_params/1"

CAMERA_FRAME = "camera"
BASE_FRAME = "base"
FLANGE_FRAME = "flange"
TCP_FRAME = "tcp"


def finite_or_none(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, so it is valid JSON (NaN is not)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    return value


# ------------------------------------------------------------------------------ perception <-> JSON


def shoe_to_json(shoe: PerceivedShoe) -> dict[str, Any]:
    return {**shoe.to_json(), "confidence": list(shoe.confidence), "pixel_bbox": list(shoe.pixel_bbox)}


def box_to_json(box: PerceivedBox) -> dict[str, Any]:
    return {"p_a": box.p_a.tolist(), "p_b": box.p_b.tolist(), "p_c": box.p_c.tolist(),
            "center": box.center.tolist(), "x_axis": box.x_axis.tolist(), "y_axis": box.y_axis.tolist(),
            "size": list(box.size)}


def perception_to_json(perception: Perception) -> dict[str, Any]:
    """Everything the planner reads of a perception (base frame, metres), JSON-ready."""
    return {"ok": perception.ok, "problems": list(perception.problems), "notes": list(perception.notes),
            "table_z": perception.table_z,
            "stamp": perception.stamp, "timings_ms": dict(perception.timings_ms),
            "shoes": [shoe_to_json(s) for s in perception.shoes],
            "shoes_in_box": [shoe_to_json(s) for s in perception.shoes_in_box],
            "box": None if perception.box is None else box_to_json(perception.box)}


def _vector(value: Any) -> NDArray[np.float64]:
    return np.array([math.nan if v is None else float(v) for v in value], dtype=np.float64)


def shoe_from_json(obj: dict[str, Any]) -> PerceivedShoe:
    """Inverse of :func:`shoe_to_json`; KeyError or ValueError on a field that is missing or wrong."""
    keypoints = np.array([_vector(obj["keypoints"][name]) for name in KEYPOINT_NAMES])
    side = obj.get("visible_side")
    bbox = tuple(int(v) for v in obj.get("pixel_bbox", (0, 0, 0, 0)))
    return PerceivedShoe(keypoints, tuple(bool(v) for v in obj["visible"]),
                         tuple(float(v) for v in obj.get("confidence", [0.0] * len(KEYPOINT_NAMES))),
                         ShoeState(obj["state"]), None if side is None else VisibleSide(side),
                         _vector(obj["position"]), float(obj["yaw"]), float(obj["width"]), float(obj["height"]),
                         float(obj["length"]), (bbox[0], bbox[1], bbox[2], bbox[3]))


def box_from_json(obj: dict[str, Any]) -> PerceivedBox:
    size = tuple(float(v) for v in obj["size"])
    return PerceivedBox(_vector(obj["p_a"]), _vector(obj["p_b"]), _vector(obj["p_c"]), _vector(obj["center"]),
                        _vector(obj["x_axis"]), _vector(obj["y_axis"]), (size[0], size[1], size[2]))


def perception_from_json(obj: dict[str, Any]) -> Perception:
    """Inverse of :func:`perception_to_json`; KeyError or ValueError on a field that is missing or wrong."""
    box = obj.get("box")
    return Perception(tuple(shoe_from_json(s) for s in obj["shoes"]),
                      None if box is None else box_from_json(box),
                      tuple(shoe_from_json(s) for s in obj.get("shoes_in_box", [])),
                      tuple(str(p) for p in obj.get("problems", [])), float(obj.get("table_z", 0.0)),
                      float(obj.get("stamp", 0.0)), {k: float(v) for k, v in (obj.get("timings_ms") or {}).items()})


# ------------------------------------------------------------------------------ the tree's decision


def decision_to_json(perception: Perception, params: PackParams) -> dict[str, Any]:
    """The step the packing planner takes next on ``perception`` (:func:`behaviours.decisions.decide`).

    ``step`` is the step's signature (``push(bottom->inside)``), or None with ``why`` when no step
    applies (packed, not a pair, a box that needs a hand); ``shoe_xy`` is where the shoe it moves lies.
    """
    situation = decisions.situation_from(perception)
    try:
        step = decisions.decide(situation, params)
    except decisions.NoStep as exc:
        return {"skill": None, "step": None, "shoe_xy": None, "why": f"no step: {exc}"}
    if step is None:
        return {"skill": None, "step": None, "shoe_xy": None, "why": decisions.explain(situation, params)}
    return {"skill": step.skill, "step": step.signature,
            "shoe_xy": None if step.shoe is None else list(step.shoe.xy), "why": None}


def params_from_json(obj: dict[str, Any]) -> PackParams:
    """The :class:`PackParams` of a ``/tree/params`` message; ValueError or TypeError naming what is wrong."""
    return PackParams(**obj)
