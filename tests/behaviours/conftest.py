"""Fixtures of the behaviour tests: writing a perception on the blackboard, and a bottom+side pair.

The scripted station stand-ins (``fake_world``, ``fake_skills``, ``install`` ...) come from
``tests/conftest.py``, shared with the tree tests.
"""

from __future__ import annotations

from collections.abc import Callable

import py_trees
import pytest

from behaviours import world_model as wm
from domain.perceived import PerceivedShoe, Perception
from domain.scene import ShoeState, VisibleSide


def _set_perception(perception: Perception) -> None:
    client = py_trees.blackboard.Client(name="test")
    client.register_key(key=wm.PERCEPTION, access=py_trees.common.Access.WRITE)
    client.set(wm.PERCEPTION, perception, overwrite=True)


@pytest.fixture
def set_perception() -> Callable[[Perception], None]:
    """``set_perception(perception)``: write it on the blackboard, as the Perceive behaviour does."""
    return _set_perception


@pytest.fixture
def bottom_and_side(
        perceived: Callable[[ShoeState, VisibleSide | None, float, float], PerceivedShoe]) -> Callable[[], Perception]:
    """``bottom_and_side()``: a perception of a shoe sole up and one on its side, inside up."""

    def make() -> Perception:
        return Perception(shoes=(perceived(ShoeState.BOTTOM, None, 0.5, 0.0),
                                 perceived(ShoeState.SIDE, VisibleSide.INSIDE, 0.5, -0.2)))

    return make
