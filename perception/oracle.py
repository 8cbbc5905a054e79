"""Ground-truth "perception" from a simulator snapshot, for tests and ``--perception oracle`` runs.

It reports what a perfect perception pipeline would: the semantic keypoints of domain.scene (with
optional seeded Gaussian noise), the state by the visibility rule of eq. s1, the pose (toe-heel
midpoint, yaw of eq. 5) and the section size as the shoe lies now. Held shoes are left out; shoes
in the box go to ``shoes_in_box``.
"""

from __future__ import annotations

import math

import numpy as np

from domain.perceived import KEYPOINT_NAMES, PerceivedBox, PerceivedShoe, Perception
from domain.scene import (
    BoxPlacement,
    SceneSnapshot,
    ShoeInScene,
    ShoeState,
    VisibleSide,
    shoe_keypoints_world,
)


def state_from_visibility(visible: tuple[bool, ...]) -> tuple[ShoeState, VisibleSide | None]:
    """Eq. s1: all keypoints seen = top; inside or outside hidden = side; topline hidden = bottom."""
    if len(visible) != len(KEYPOINT_NAMES):
        raise ValueError(f"expected {len(KEYPOINT_NAMES)} visibility flags, got {len(visible)}")
    _, _, topline, outside, inside = visible
    if not (outside and inside):
        if not outside and not inside:
            raise ValueError("both side keypoints hidden: no state by eq. s1")
        return ShoeState.SIDE, VisibleSide.OUTSIDE if outside else VisibleSide.INSIDE
    if not topline:
        return ShoeState.BOTTOM, None
    return ShoeState.TOP, None


def section_size(shoe: ShoeInScene) -> tuple[float, float]:
    """(across, up): the shoe's extent across its heading on the table and its height above the table now."""
    rot = np.array(shoe.pose.rotation)
    dims = np.array([shoe.size.length, shoe.size.width, shoe.size.height])
    x = rot[:, 0]
    heading = np.array([x[0], x[1], 0.0])
    n = float(np.linalg.norm(heading))
    heading = heading / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    across = np.cross(np.array([0.0, 0.0, 1.0]), heading)
    return float(np.sum(np.abs(across @ rot) * dims)), float(np.sum(np.abs(rot[2]) * dims))


def perceive_shoe(
    shoe: ShoeInScene,
    noise_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> PerceivedShoe:
    """One shoe as perfect (or noisy, ``noise_m`` standard deviation per coordinate) perception sees it."""
    keypoints, visible = shoe_keypoints_world(shoe)
    if noise_m > 0.0:
        gen = rng if rng is not None else np.random.default_rng(0)
        keypoints = keypoints + gen.normal(0.0, noise_m, keypoints.shape)
    state, side = state_from_visibility(visible)
    toe, heel = keypoints[0], keypoints[1]
    position = (toe + heel) / 2.0
    yaw = math.atan2(float(toe[1] - heel[1]), float(toe[0] - heel[0]))  # eq. 5 against the base x axis
    across, up = section_size(shoe)
    return PerceivedShoe(
        keypoints=keypoints,
        visible=visible,
        confidence=tuple(1.0 if v else 0.0 for v in visible),
        state=state,
        visible_side=side,
        position=position,
        yaw=yaw,
        width=across,
        height=up,
        length=float(np.linalg.norm(toe - heel)),
    )


def perceive_box(box: BoxPlacement) -> PerceivedBox:
    kp = box.keypoints()
    return PerceivedBox(
        p_a=kp["P_A"],
        p_b=kp["P_B"],
        p_c=kp["P_C"],
        center=np.array(box.center, dtype=float),
        x_axis=box.x_axis,
        y_axis=box.y_axis,
        size=(float(box.size[0]), float(box.size[1]), float(box.size[2])),
    )


def oracle_perception(
    snapshot: SceneSnapshot, *, noise_m: float = 0.0, seed: int | None = None
) -> Perception:
    """Perception of a snapshot from ground truth; ``seed`` makes the keypoint noise repeatable."""
    if not math.isfinite(noise_m) or noise_m < 0.0:
        raise ValueError(f"noise_m must be a non-negative number, got {noise_m}")
    rng = np.random.default_rng(seed)
    on_table: list[PerceivedShoe] = []
    in_box: list[PerceivedShoe] = []
    for shoe in snapshot.shoes:
        if shoe.held:
            continue
        (in_box if shoe.in_box else on_table).append(perceive_shoe(shoe, noise_m, rng))
    return Perception(
        shoes=tuple(on_table),
        box=perceive_box(snapshot.box),
        shoes_in_box=tuple(in_box),
        table_z=snapshot.table_z,
        stamp=snapshot.stamp,
    )
