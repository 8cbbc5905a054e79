"""The shared vocabulary of a packing scene: shoe states, sides, poses of shoes and box.

These are plain values used by the simulator (ground truth), the renderer, perception (estimates)
and the planners. Conventions (documented in docs/conventions.md):

- World frame = robot base frame: x forward, z up, metres. The table top is the plane
  ``z = table_z`` (0 by default: the robot stands on the table).
- Shoe frame: origin at the toe-heel midpoint on the sole line, X from heel to toe, Z from sole to
  upper (perpendicular to the sole), Y = Z x X. For a right shoe the outside (lateral) face looks
  along -Y, for a left shoe along +Y.
- States: ``top`` = sole on the table (Z up), ``bottom`` = sole up (Z down), ``side`` = lying on a
  side face (Z horizontal); ``visible_side`` says which face looks up in the side state.
- Box frame: origin at the centre of the floor, X along the long side, Y across, Z up. The box
  keypoints: P_B and P_C are the midpoints of the two long rim edges, P_A the rim midpoint of the
  short side at +X; the box Y axis points from P_C to P_B.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray


class ShoeState(StrEnum):
    TOP = "top"
    SIDE = "side"
    BOTTOM = "bottom"


class VisibleSide(StrEnum):
    """Which side face looks up when a shoe lies on its side (the keypoint the camera sees)."""

    INSIDE = "inside"
    OUTSIDE = "outside"

    def opposite(self) -> VisibleSide:
        return VisibleSide.OUTSIDE if self is VisibleSide.INSIDE else VisibleSide.INSIDE


class Handedness(StrEnum):
    LEFT = "left"
    RIGHT = "right"

    @property
    def outside_sign(self) -> float:
        """+1 if the outside face looks along +Y of the shoe frame (left shoe), -1 for a right shoe."""
        return 1.0 if self is Handedness.LEFT else -1.0


COMBINATIONS: tuple[str, ...] = ("top+top", "top+side", "top+bottom", "side+side-io", "side+side-same",
                                 "side+bottom", "bottom+bottom")
"""The seven initial combinations of a pair (DESIGN.md contract names)."""


def rotation_z(yaw: float) -> NDArray[np.float64]:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_x(roll: float) -> NDArray[np.float64]:
    c, s = np.cos(roll), np.sin(roll)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def state_roll(state: ShoeState, visible_side: VisibleSide | None, handedness: Handedness) -> float:
    """Roll about the shoe X axis (rad) that puts a shoe lying along world x into ``state``.

    Roll 0 is the top state; rolling by +pi/2 about X turns +Y of the shoe to +z (up), so the face
    that looks along +Y becomes visible.
    """
    if state is ShoeState.TOP:
        return 0.0
    if state is ShoeState.BOTTOM:
        return np.pi
    if visible_side is None:
        raise ValueError("a shoe in the side state needs visible_side")
    plus_y_is_outside = handedness is Handedness.LEFT
    plus_y_visible = (visible_side is VisibleSide.OUTSIDE) == plus_y_is_outside
    return np.pi / 2 if plus_y_visible else -np.pi / 2


def classify_rotation(rotation: NDArray[np.float64], handedness: Handedness,
                      ) -> tuple[ShoeState, VisibleSide | None]:
    """State and visible side of a shoe from its orientation (columns X, Y, Z of the shoe frame)."""
    z_up = float(rotation[2, 2])
    if z_up > np.cos(np.radians(45)):
        return ShoeState.TOP, None
    if z_up < -np.cos(np.radians(45)):
        return ShoeState.BOTTOM, None
    plus_y_up = rotation[2, 1] > 0
    outside_up = plus_y_up == (handedness is Handedness.LEFT)
    return ShoeState.SIDE, VisibleSide.OUTSIDE if outside_up else VisibleSide.INSIDE


@dataclass(frozen=True)
class ShoePose:
    """Pose of one shoe: ``position`` of the shoe-frame origin and ``rotation`` (columns X, Y, Z)."""

    position: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...]

    @classmethod
    def from_matrix(cls, position: NDArray[np.float64], rotation: NDArray[np.float64]) -> ShoePose:
        return cls(tuple(float(v) for v in position),  # type: ignore[arg-type]
                   tuple(tuple(float(v) for v in row) for row in rotation))

    @classmethod
    def on_table(cls, x: float, y: float, yaw: float, state: ShoeState, visible_side: VisibleSide | None,
                 handedness: Handedness, z: float = 0.0) -> ShoePose:
        rotation = rotation_z(yaw) @ rotation_x(state_roll(state, visible_side, handedness))
        return cls.from_matrix(np.array([x, y, z]), rotation)

    @property
    def matrix(self) -> NDArray[np.float64]:
        t = np.eye(4)
        t[:3, :3] = np.array(self.rotation)
        t[:3, 3] = self.position
        return t

    @property
    def x_axis(self) -> NDArray[np.float64]:
        return np.array(self.rotation)[:, 0]

    @property
    def z_axis(self) -> NDArray[np.float64]:
        return np.array(self.rotation)[:, 2]


@dataclass(frozen=True)
class BoxPlacement:
    """A box on the table: floor centre, yaw of its long side, inner size (l, w, h) and wall thickness."""

    center: tuple[float, float, float]
    yaw: float
    size: tuple[float, float, float]
    wall: float = 0.004

    @property
    def x_axis(self) -> NDArray[np.float64]:
        return np.array([np.cos(self.yaw), np.sin(self.yaw), 0.0])

    @property
    def y_axis(self) -> NDArray[np.float64]:
        return np.array([-np.sin(self.yaw), np.cos(self.yaw), 0.0])

    def keypoints(self) -> dict[str, NDArray[np.float64]]:
        """P_A (short rim at +X), P_B (long rim at +Y), P_C (long rim at -Y), all at rim height."""
        c = np.array(self.center)
        length, width, height = self.size
        rim = c + np.array([0.0, 0.0, height])
        return {"P_A": rim + self.x_axis * length / 2,
                "P_B": rim + self.y_axis * width / 2,
                "P_C": rim - self.y_axis * width / 2}

    def to_json(self) -> dict[str, Any]:
        return {"center": list(self.center), "size": list(self.size), "x_axis": self.x_axis.tolist(),
                "yaw": self.yaw, "wall": self.wall}


@dataclass(frozen=True)
class ShoeSize:
    """Outer size of a shoe in its own frame: length along X, width along Y, height along Z (m)."""

    length: float
    width: float
    height: float


@dataclass(frozen=True)
class ShoeInScene:
    """Ground truth of one shoe: which one, its type and size, pose, state, and whether it is in the box."""

    name: str  # "left" or "right"
    handedness: Handedness
    shoe_type: str
    size: ShoeSize
    pose: ShoePose
    state: ShoeState
    visible_side: VisibleSide | None
    in_box: bool = False
    held: bool = False

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "handedness": str(self.handedness), "type": self.shoe_type,
                "position": list(self.pose.position), "x_axis": self.pose.x_axis.tolist(),
                "z_axis": self.pose.z_axis.tolist(), "state": str(self.state),
                "visible_side": None if self.visible_side is None else str(self.visible_side),
                "in_box": self.in_box, "held": self.held}


@dataclass(frozen=True)
class SceneSnapshot:
    """Everything a renderer or a ground-truth check needs of the cell at one instant."""

    table_z: float
    box: BoxPlacement
    box_type: str
    shoes: tuple[ShoeInScene, ...]
    stamp: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {"table_z": self.table_z, "box": {"type": self.box_type, **self.box.to_json()},
                "shoes": [s.to_json() for s in self.shoes], "stamp": self.stamp}


# ------------------------------------------------------------------------------------- cell layout

DEFAULT_TABLE_Z = 0.0
DEFAULT_BOX_CENTER: tuple[float, float, float] = (0.55, 0.27, 0.0)
DEFAULT_BOX_YAW = 0.0
SHOE_AREA: tuple[tuple[float, float], tuple[float, float]] = ((0.34, 0.64), (-0.32, 0.02))
"""Where shoes start on the table: (x_min, x_max), (y_min, y_max) of their midpoints, metres."""


def default_camera_pose() -> NDArray[np.float64]:
    """world_T_camera of the D415 above the table, looking straight down.

    Optical frame: z along the view (world -z), image x to the right = world +y, image y down =
    world +x. At 1.0 m above the table a 640x480 D415 sees 1.04 m (y) x 0.78 m (x) of it: the shoe
    area with a roll's margin on every side (a push or topple moves a shoe about 10 cm; at 0.95 m and
    5 cm further along +x, 13 % of the simulated pairs of one type packed with camera perception ended with
    a shoe partly out of view), and the box.
    """
    t = np.eye(4)
    t[:3, :3] = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    t[:3, 3] = (0.50, -0.05, 1.00)
    return t


# ----------------------------------------------------------------------------- semantic keypoints

KEYPOINT_ORDER: tuple[str, ...] = ("toe", "heel", "topline", "outside", "inside")


def keypoints_in_shoe_frame(size: ShoeSize, handedness: Handedness) -> NDArray[np.float64]:
    """The five semantic keypoints (5x3, shoe frame) of a shoe of this size, in KEYPOINT_ORDER.

    Toe and heel at the ends of the X axis, topline on the collar opening towards the heel, outside
    and inside in the middle of the lateral and medial faces.
    """
    length, width, height = size.length, size.width, size.height
    s = handedness.outside_sign
    return np.array([
        [length / 2, 0.0, 0.35 * height],
        [-length / 2, 0.0, 0.35 * height],
        [-0.20 * length, 0.0, height],
        [0.0, s * width / 2, 0.40 * height],
        [0.0, -s * width / 2, 0.40 * height],
    ])



def keypoint_visibility(rotation: NDArray[np.float64], handedness: Handedness) -> tuple[bool, ...]:
    """Which keypoints a camera above the table sees (the rule behind eq. s1).

    Toe and heel are always visible. The topline (collar) is hidden when the shoe lies sole up; the
    outside (inside) point is hidden when that face lies on the table.
    """
    up = np.array([0.0, 0.0, 1.0]) @ rotation  # world up expressed in the shoe frame
    s = handedness.outside_sign
    hidden_below = -0.5
    return (True, True,
            bool(up[2] > hidden_below),
            bool(s * up[1] > hidden_below),
            bool(-s * up[1] > hidden_below))


def shoe_keypoints_world(shoe: ShoeInScene) -> tuple[NDArray[np.float64], tuple[bool, ...]]:
    """Ground-truth keypoints (5x3, world frame) and their visibility for a shoe in the scene."""
    local = keypoints_in_shoe_frame(shoe.size, shoe.handedness)
    rotation = np.array(shoe.pose.rotation)
    return local @ rotation.T + np.array(shoe.pose.position), keypoint_visibility(rotation, shoe.handedness)
