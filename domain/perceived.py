"""What perception hands the planner: perceived shoes, box and the problems it found.

Everything is in the robot base frame (metres). A perception result never invents a pose: when a
shoe or the box cannot be seen, the result says so in ``problems`` and leaves the field empty.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from domain.scene import ShoeState, VisibleSide

KEYPOINT_NAMES: tuple[str, ...] = ("toe", "heel", "topline", "outside", "inside")
"""Heat-map channel order of KeypointNet and of every keypoint array in this package."""


@dataclass(frozen=True)
class PerceivedShoe:
    """One shoe as perception estimates it.

    ``keypoints``: 5x3 base-frame points in KEYPOINT_NAMES order; ``visible``: 5 bools (confidence
    above threshold). ``position`` is the toe-heel midpoint on the table, ``yaw`` the heading of
    heel->toe (eq. 5 against the base x axis), ``width``/``height`` the section size the toppling
    skills need (W across, H up, as it lies now), ``length`` the toe-heel distance.
    """

    keypoints: NDArray[np.float64]
    visible: tuple[bool, ...]
    confidence: tuple[float, ...]
    state: ShoeState
    visible_side: VisibleSide | None
    position: NDArray[np.float64]
    yaw: float
    width: float
    height: float
    length: float
    pixel_bbox: tuple[int, int, int, int] = (0, 0, 0, 0)

    @property
    def x_axis(self) -> NDArray[np.float64]:
        return np.array([np.cos(self.yaw), np.sin(self.yaw), 0.0])

    def keypoint(self, name: str) -> NDArray[np.float64]:
        return np.asarray(self.keypoints[KEYPOINT_NAMES.index(name)], dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        return {"state": str(self.state), "visible_side": None if self.visible_side is None else str(self.visible_side),
                "position": self.position.tolist(), "yaw": self.yaw, "width": self.width,
                "height": self.height, "length": self.length,
                "keypoints": {n: self.keypoints[i].tolist() for i, n in enumerate(KEYPOINT_NAMES)},
                "visible": list(self.visible)}


@dataclass(frozen=True)
class PerceivedBox:
    """The box: keypoints P_A, P_B, P_C on the rim, centre of the floor, axes, inner size (l, w, h)."""

    p_a: NDArray[np.float64]
    p_b: NDArray[np.float64]
    p_c: NDArray[np.float64]
    center: NDArray[np.float64]
    x_axis: NDArray[np.float64]
    y_axis: NDArray[np.float64]
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Perception:
    """One perception of the scene: shoes on the table, shoes already in the box, the box, problems."""

    shoes: tuple[PerceivedShoe, ...] = ()
    box: PerceivedBox | None = None
    shoes_in_box: tuple[PerceivedShoe, ...] = ()
    problems: tuple[str, ...] = ()
    table_z: float = 0.0
    stamp: float = 0.0
    timings_ms: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    """What perception decided beyond the frame itself, in words (a catalogue value used for a reading
    far from it, a keypoint placed by the type's length, a state the type cannot rest in): the result
    is usable, and a person reading a failure can see where it did not come from the frame alone."""

    @property
    def ok(self) -> bool:
        return not self.problems
