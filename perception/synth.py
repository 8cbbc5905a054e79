"""Synthetic labelled scenes: random pairs of shoes on the table (and sometimes one in the box).

A station trains on its own labelled photos; until then the renderer provides images whose labels come
from the 3D scene. Scenes are drawn from the cell layout (domain.scene.SHOE_AREA, box at
DEFAULT_BOX_CENTER) with every shoe type, state, visible side and yaw, small tilts (so roll has
something to estimate), and non-overlapping shoes fully in view. Each type is drawn at its catalogue
nominal size (the shoe file's ``nominal_size_mm``) and with its catalogue appearance; the default types
are the catalogue index's ``paper_shoes``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from domain.catalogue import load_shoe, paper_shoes
from domain.scene import (
    DEFAULT_BOX_CENTER,
    DEFAULT_BOX_YAW,
    SHOE_AREA,
    BoxPlacement,
    Handedness,
    SceneSnapshot,
    ShoeInScene,
    ShoePose,
    ShoeSize,
    ShoeState,
    VisibleSide,
    rotation_x,
    rotation_z,
    state_roll,
)
from hal.sim.render import Renderer, ShoeLabel, rest_on_table
from perception.dataset import CocoWriter
from perception.provenance import DataOrigin


@cache
def nominal_size(shoe_type: str) -> ShoeSize:
    """The catalogue's nominal size of ``shoe_type`` (name or file); CatalogueError names the file and key
    when the type or its ``nominal_size_mm`` is missing: never another type's size."""
    return load_shoe(shoe_type).nominal_size


STATE_CHOICES: tuple[tuple[ShoeState, VisibleSide | None], ...] = (
    (ShoeState.TOP, None), (ShoeState.SIDE, VisibleSide.INSIDE), (ShoeState.SIDE, VisibleSide.OUTSIDE),
    (ShoeState.BOTTOM, None))


def random_shoe(rng: np.random.Generator, name: str, handedness: Handedness, shoe_type: str, scale: float,
                xy: tuple[float, float], yaw: float, state: ShoeState, side: VisibleSide | None,
                tilt_deg: float, table_z: float, in_box: bool = False) -> ShoeInScene:
    """One shoe resting on the table (or box floor) in ``state``, tilted by up to ``tilt_deg`` about X."""
    nominal = nominal_size(shoe_type)
    size = ShoeSize(nominal.length * scale, nominal.width * scale * rng.uniform(0.95, 1.05),
                    nominal.height * scale * rng.uniform(0.92, 1.08))
    roll = state_roll(state, side, handedness) + np.radians(rng.uniform(-tilt_deg, tilt_deg))
    rotation = rotation_z(yaw) @ rotation_x(roll)
    pose = ShoePose.from_matrix(np.array([xy[0], xy[1], table_z - 1.0]), rotation)
    shoe = ShoeInScene(name, handedness, shoe_type, size, pose, state, side, in_box=in_box)
    return rest_on_table(shoe, table_z)


def _footprint(shoe: ShoeInScene) -> NDArray[np.float32]:
    """Table footprint (4 x 2, metres) of the shoe's bounding box, with a 2 cm margin."""
    s = shoe.size
    corners = np.array([[sx * (s.length / 2 + 0.02), sy * (s.width / 2 + 0.02), z] for sx in (-1, 1)
                        for sy in (-1, 1) for z in (-0.02, s.height + 0.02)])
    pts = (corners @ np.array(shoe.pose.rotation).T + np.array(shoe.pose.position))[:, :2]
    return np.asarray(cv2.convexHull(pts.astype(np.float32)), dtype=np.float32).reshape(-1, 2)


def _overlap(a: NDArray[np.float32], b: NDArray[np.float32]) -> bool:
    area, _ = cv2.intersectConvexConvex(a, b)
    return bool(area > 0)


def random_snapshot(rng: np.random.Generator, renderer: Renderer | None = None,
                    shoe_types: Sequence[str] | None = None, n_shoes: int = 2,
                    p_in_box: float = 0.15, tilt_deg: float = 4.0, stamp: float = 0.0,
                    _retries: int = 20) -> SceneSnapshot:
    """A random scene: the box near its default place and ``n_shoes`` of one type (a pair by default).

    ``shoe_types`` default to the catalogue index's ``paper_shoes``. With a renderer, shoes are resampled
    until all of them are fully in its view.
    """
    shoe_types = paper_shoes() if shoe_types is None else shoe_types
    table_z = 0.0
    box = BoxPlacement((DEFAULT_BOX_CENTER[0] + rng.uniform(-0.02, 0.02), DEFAULT_BOX_CENTER[1] +
                        rng.uniform(-0.015, 0.015), table_z), DEFAULT_BOX_YAW + rng.uniform(-0.08, 0.08),
                       (rng.uniform(0.31, 0.35), rng.uniform(0.19, 0.22), rng.uniform(0.10, 0.13)))
    shoe_type = str(rng.choice(list(shoe_types)))
    scale = rng.uniform(0.9, 1.08)
    shoes: list[ShoeInScene] = []
    footprints: list[NDArray[np.float32]] = []
    (x_lo, x_hi), (y_lo, y_hi) = SHOE_AREA
    for k in range(n_shoes):
        handedness = Handedness.LEFT if k % 2 == 0 else Handedness.RIGHT
        name = "left" if handedness is Handedness.LEFT else f"right{'' if k < 2 else k}"
        in_box = k == 0 and rng.random() < p_in_box
        for _attempt in range(200):
            state, side = STATE_CHOICES[int(rng.integers(len(STATE_CHOICES)))]
            if in_box:
                state, side = ShoeState.SIDE, STATE_CHOICES[int(rng.integers(1, 3))][1]
                along = rng.uniform(-0.01, 0.01)
                across = rng.uniform(-0.03, 0.03)
                xy = (box.center[0] + along * np.cos(box.yaw) - across * np.sin(box.yaw),
                      box.center[1] + along * np.sin(box.yaw) + across * np.cos(box.yaw))
                yaw = box.yaw + (0.0 if rng.random() < 0.5 else np.pi) + rng.uniform(-0.05, 0.05)
                support = table_z + 0.003
            else:
                xy = (rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi))
                yaw = rng.uniform(-np.pi, np.pi)
                support = table_z
            shoe = random_shoe(rng, name, handedness, shoe_type, scale, xy, yaw, state, side, tilt_deg, support,
                               in_box)
            fp = _footprint(shoe)
            if any(_overlap(fp, other) for other in footprints):
                continue
            if renderer is not None and not _in_view(renderer, shoe):
                continue
            shoes.append(shoe)
            footprints.append(fp)
            break
        else:  # this layout left no room: draw a new scene (bounded by the caller's retries)
            if _retries <= 0:
                raise RuntimeError("could not place the shoes without overlap; widen SHOE_AREA or use fewer shoes")
            return random_snapshot(rng, renderer, shoe_types, n_shoes, p_in_box, tilt_deg, stamp, _retries - 1)
    box_fp = _box_footprint(box)
    for shoe, fp in zip(shoes, footprints, strict=True):
        if not shoe.in_box and _overlap(fp, box_fp):  # keep shoes on the table off the box
            return random_snapshot(rng, renderer, shoe_types, n_shoes, p_in_box, tilt_deg, stamp, _retries - 1)
    return SceneSnapshot(table_z, box, "standard", tuple(shoes), stamp)


def _box_footprint(box: BoxPlacement) -> NDArray[np.float32]:
    hl, hw = box.size[0] / 2 + box.wall, box.size[1] / 2 + box.wall
    c = np.array(box.center[:2])
    pts = [c + box.x_axis[:2] * sx * hl + box.y_axis[:2] * sy * hw for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return np.array(pts, np.float32)


def _in_view(renderer: Renderer, shoe: ShoeInScene, margin: float = 4.0) -> bool:
    s = shoe.size
    corners = np.array([[sx * s.length / 2, sy * s.width / 2, z] for sx in (-1, 1) for sy in (-1, 1)
                        for z in (0.0, s.height)])
    px = renderer.project(corners @ np.array(shoe.pose.rotation).T + np.array(shoe.pose.position))
    k = renderer.intrinsics
    return bool(np.all((px >= margin) & (px < [k.width - margin, k.height - margin])))


def render_scene(renderer: Renderer, rng: np.random.Generator, **kwargs: object) -> tuple[
        SceneSnapshot, NDArray[np.uint8], NDArray[np.uint16], list[ShoeLabel]]:
    """A random snapshot and its labelled rendering."""
    snapshot = random_snapshot(rng, renderer, **kwargs)  # type: ignore[arg-type]
    color, depth, labels = renderer.render_labelled(snapshot)
    return snapshot, color, depth, labels


def write_dataset(out: str | Path, n: int, seed: int = 0, renderer: Renderer | None = None,
                  progress: bool = False) -> Path:
    """Render ``n`` random scenes into a COCO keypoints dataset folder; returns the annotation file."""
    if n <= 0:
        raise ValueError(f"n: need at least one image, got {n}")
    renderer = renderer or Renderer(seed=seed)
    rng = np.random.default_rng(seed)
    writer = CocoWriter(out, renderer.intrinsics, renderer.world_T_camera, origin=DataOrigin("synth", seed))
    iterator = range(n)
    for i in tqdm(iterator, desc="synth", unit="img", disable=not progress):
        snapshot, color, depth, labels = render_scene(renderer, rng, stamp=float(i))
        writer.add(color, depth, labels, snapshot)
    return writer.close()
