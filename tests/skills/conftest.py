"""Fixtures of the skill tests: hand-built scenes of one shoe and the box, perceived by the oracle."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from domain.perceived import PerceivedShoe
from domain.scene import BoxPlacement, ShoeInScene
from skills.plan import SkillContext
from tests.skills import scenes


@pytest.fixture
def scene_box() -> BoxPlacement:
    """The box of the hand-built scenes, at the default box centre."""
    return scenes.BOX


@pytest.fixture
def shoe_in_scene() -> Callable[..., ShoeInScene]:
    """``shoe_in_scene(state, visible=None, hand=LEFT, x=0.5, y=-0.2, yaw=0.3)``: a sports shoe at rest."""
    return scenes.shoe_in_scene


@pytest.fixture
def context() -> Callable[..., tuple[SkillContext, tuple[PerceivedShoe, ...]]]:
    """``context(*shoes, box=scene_box, q=HOME_Q)``: the skill context of that scene and its perceived shoes."""
    return scenes.context
