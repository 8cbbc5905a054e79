"""Hand-built scenes for the planner tests: one shoe on the table and the box, perceived by the oracle.

Imported only by ``tests/skills/conftest.py``, which hands them to the tests as fixtures.
"""

from __future__ import annotations

import numpy as np

from domain.perceived import PerceivedShoe
from domain.scene import (
    DEFAULT_BOX_CENTER,
    BoxPlacement,
    Handedness,
    SceneSnapshot,
    ShoeInScene,
    ShoePose,
    ShoeSize,
    ShoeState,
    VisibleSide,
)
from hal.robot import HOME_Q, default_robot
from perception.oracle import oracle_perception
from skills.plan import SkillContext

SIZE = ShoeSize(0.281, 0.10, 0.11)
BOX = BoxPlacement(DEFAULT_BOX_CENTER, 0.0, (0.30, 0.22, 0.11))


def shoe_in_scene(
    state: ShoeState,
    visible: VisibleSide | None = None,
    hand: Handedness = Handedness.LEFT,
    x: float = 0.5,
    y: float = -0.2,
    yaw: float = 0.3,
) -> ShoeInScene:
    """A shoe at rest: origin (sole line) on the table, at W/2 on its side, at H sole up."""
    z = {ShoeState.TOP: 0.0, ShoeState.SIDE: SIZE.width / 2, ShoeState.BOTTOM: SIZE.height}[state]
    pose = ShoePose.on_table(x, y, yaw, state, visible, hand, z=z)
    return ShoeInScene(hand.value, hand, "sports", SIZE, pose, state, visible)


def context(
    *shoes: ShoeInScene,
    box: BoxPlacement = BOX,
    q: tuple[float, ...] = HOME_Q,
) -> tuple[SkillContext, tuple[PerceivedShoe, ...]]:
    per = oracle_perception(SceneSnapshot(0.0, box, "sports", tuple(shoes)))
    return SkillContext(per, np.array(q), default_robot()), per.shoes
