"""`cell run --record DIR`: what a person needs to see afterwards what the cell did.

Per pair a folder ``DIR/pair-NNN/`` with
- ``perceive-NN.png``: the camera frame of each perception with the keypoints drawn (filled disc =
  visible, ring = hidden; toe red, heel blue, topline yellow, outside magenta, inside cyan; box
  keypoints P_A, P_B, P_C green) and the perceived state written next to each shoe;
- ``tree-NN.txt`` and ``tree-NN.svg``: the tree with every node's status after each skill ended
  (py_trees ascii; the outline picture of trees.render, coloured by status);
- ``section-NN-<event>.png``: the section physics of a topple, contact or drop, when the simulator
  runs in this process and kept a trace of the episode (``CellWorld.last_result.trace``);
- ``summary.json``: the pair's JSON summary;
- ``replay.html`` and ``replay.gif``: the pair played step by step (cell.tools.pair_replay), written
  when the summary arrives.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import py_trees
from numpy.typing import NDArray

from behaviours.perceive import FrameReader, PerceptionSource, expect_pair
from cell.runtime.observers import PairObserver
from cell.tools.pair_replay import PairRecording, TreeSnapshot, write_replay
from domain.perceived import Perception
from hal.messages import CameraIntrinsics, RgbdFrame
from trees.render import svg_tree

if TYPE_CHECKING:
    from hal.sim.world import CellWorld
    from perception.prior import ShoePrior

KEYPOINT_COLOURS = ((230, 40, 40), (40, 90, 230), (240, 210, 30), (220, 40, 220), (30, 210, 230))
BOX_COLOUR = (40, 200, 60)


def project(points: NDArray[np.float64], intrinsics: CameraIntrinsics,
            world_T_camera: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pixels (N x 2) of base-frame points seen by a pinhole camera at ``world_T_camera``."""
    cam_T_world = np.linalg.inv(world_T_camera)
    p = np.asarray(points, dtype=float) @ cam_T_world[:3, :3].T + cam_T_world[:3, 3]
    z = np.where(np.abs(p[:, 2]) < 1e-9, 1e-9, p[:, 2])
    return np.column_stack([intrinsics.fx * p[:, 0] / z + intrinsics.cx, intrinsics.fy * p[:, 1] / z + intrinsics.cy])


def draw_perception(frame: RgbdFrame, perception: Perception, world_T_camera: NDArray[np.float64]) -> NDArray[np.uint8]:
    """The frame's colour image (RGB) with the perceived keypoints, states and box keypoints drawn, the
    first problems at the top (red) and the first notes at the bottom (yellow)."""
    image = np.ascontiguousarray(frame.color.copy())
    for shoe in (*perception.shoes, *perception.shoes_in_box):
        px = project(shoe.keypoints, frame.intrinsics, world_T_camera)
        for (u, v), seen, colour in zip(px, shoe.visible, KEYPOINT_COLOURS, strict=False):
            cv2.circle(image, (int(round(u)), int(round(v))), 5, colour, -1 if seen else 2, cv2.LINE_AA)
        label = str(shoe.state) + (f"/{shoe.visible_side}" if shoe.visible_side is not None else "")
        u, v = px[:2].mean(axis=0)
        cv2.putText(image, label, (int(u) + 8, int(v)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1,
                    cv2.LINE_AA)
    if perception.box is not None:
        box = perception.box
        for name, point in (("P_A", box.p_a), ("P_B", box.p_b), ("P_C", box.p_c)):
            (u, v), = project(np.array([point]), frame.intrinsics, world_T_camera)
            cv2.drawMarker(image, (int(u), int(v)), BOX_COLOUR, cv2.MARKER_CROSS, 12, 2)
            cv2.putText(image, name, (int(u) + 6, int(v) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, BOX_COLOUR, 1)
    for i, problem in enumerate(perception.problems[:4]):
        cv2.putText(image, problem[:90], (6, 16 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 80, 80), 1)
    notes = perception.notes[:4]  # what perception decided beyond the frame, at the bottom
    for i, note in enumerate(notes):
        y = image.shape[0] - 8 - 16 * (len(notes) - 1 - i)
        cv2.putText(image, note[:100], (6, y), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 220, 90), 1, cv2.LINE_AA)
    return image


class Recorder(PairObserver):
    """Writes one pair's pictures and tree snapshots under ``root/pair-NNN/`` (created on demand), and
    its replay once the pair's summary arrives."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.pair_dir = self.root
        self.recording = PairRecording(self.root)
        self.replays: list[Path] = []

    def start_pair(self, index: int) -> Path:
        self.pair_dir = self.root / f"pair-{index:03d}"
        self.pair_dir.mkdir(parents=True, exist_ok=True)
        self.recording = PairRecording(self.pair_dir)
        return self.pair_dir

    def frame(self, frame: RgbdFrame, perception: Perception, world_T_camera: NDArray[np.float64]) -> Path:
        path = self.pair_dir / f"perceive-{len(self.recording.frames) + 1:02d}.png"
        image = draw_perception(frame, perception, world_T_camera)
        if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {path}")
        self.recording.frames.append(path)
        return path

    def tree(self, root: py_trees.behaviour.Behaviour, label: str) -> Path:
        number = len(self.recording.snapshots) + 1
        path = self.pair_dir / f"tree-{number:02d}.txt"
        path.write_text(f"after step {number}: {label}\n\n"
                        + py_trees.display.ascii_tree(root, show_status=True), encoding="utf-8")
        svg = path.with_suffix(".svg")
        svg.write_text(svg_tree(root, show_status=True), encoding="utf-8")
        self.recording.snapshots.append(TreeSnapshot(label, svg, len(self.recording.frames)))
        return path

    def section(self, world: CellWorld, label: str) -> Path | None:
        """A picture of the world's last section episode, if it kept a trace (else None)."""
        result = world.last_result
        if result is None or not result.trace:
            return None
        from hal.sim.pictures import save_strip

        snapshots = self.recording.snapshots
        path = save_strip(world.shoe_model, result, self.pair_dir / f"section-{len(snapshots):02d}-{label}.png",
                          title=label)
        if snapshots:
            snapshots[-1] = replace(snapshots[-1], section=path)
        return path

    def summary(self, summary: dict[str, Any]) -> Path:
        """Write ``summary.json``, then the pair's replay (``replay.html``, ``replay.gif``)."""
        path = self.pair_dir / "summary.json"
        path.write_text(json.dumps(summary, indent=1), encoding="utf-8")
        html, _ = write_replay(self.recording, summary, marker_colours=(*KEYPOINT_COLOURS, BOX_COLOUR))
        self.replays.append(html)
        return path

    def written(self, pairs: int) -> str:
        files = (f"recorded {pairs} pair(s) in {self.root}/pair-NNN/ (perceive-NN.png frames with the keypoints, "
                 "tree-NN.txt and .svg, summary.json)")
        if not self.replays:
            return files
        where = self.replays[0] if len(self.replays) == 1 else f"{self.root}/pair-NNN/replay.html"
        return f"{files}; replay: open {where} in a browser (replay.gif beside it)"


class RecordingPerception:
    """A perception source that also hands each perception, with its camera frame, to an observer.

    With KeypointNet the frame is the one perception used (``camera`` is the tee that
    :class:`behaviours.perceive.CameraPerception` reads through); with the oracle one extra frame is
    captured for the picture.
    """

    def __init__(self, source: PerceptionSource, camera: FrameReader, recorder: PairObserver,
                 world_T_camera: NDArray[np.float64],
                 capture_timeout_s: float = 5.0) -> None:
        self.source = source
        self.camera = camera
        self.recorder = recorder
        self.world_T_camera = world_T_camera
        self.capture_timeout_s = capture_timeout_s

    def perceive(self) -> Perception:
        tee = self.camera if isinstance(self.camera, FrameTee) else None
        if tee is not None:
            tee.last_frame = None
        perception = self.source.perceive()
        frame = tee.last_frame if tee is not None else None
        if frame is None:
            frame = self.camera.read(timeout=self.capture_timeout_s)
        self.recorder.frame(frame, perception, self.world_T_camera)
        return perception

    def expect_pair(self, prior: ShoePrior | None) -> None:
        expect_pair(self.source, prior)


class FrameTee:
    """A camera wrapper that remembers the last frame read (so the recorder draws on the perceived frame)."""

    def __init__(self, camera: FrameReader) -> None:
        self.camera = camera
        self.last_frame: RgbdFrame | None = None

    def read(self, timeout: float | None = None) -> RgbdFrame:
        self.last_frame = self.camera.read(timeout=timeout)
        return self.last_frame

