"""PackParams: every value checked on construction, the optional side_topple defaults to auto, first_by_contact off."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from behaviours import world_model as wm
from skills.params import SideRotation

if TYPE_CHECKING:
    from collections.abc import Callable

    from behaviours.world_model import PackParams


def test_side_topple_defaults_to_auto_and_takes_the_named_rotations(pack_params: Callable[..., PackParams]) -> None:
    assert pack_params().side_topple is SideRotation.AUTO
    assert wm.OPTIONAL == {"side_topple": SideRotation.AUTO, "first_by_contact": False}
    chosen = pack_params(side_topple="slender")
    assert chosen.side_topple is SideRotation.SLENDER
    assert chosen.to_json()["side_topple"] == "slender"
    assert wm.check_param("side_topple", "paper") is None


def test_first_by_contact_is_off_unless_a_tree_asks(pack_params: Callable[..., PackParams]) -> None:
    assert pack_params().first_by_contact is False
    assert pack_params(first_by_contact=True).to_json()["first_by_contact"] is True
    with pytest.raises(ValueError, match="first_by_contact: expected true or false, got 'yes'"):
        pack_params(first_by_contact="yes")


def test_a_bad_side_topple_is_refused_by_name(pack_params: Callable[..., PackParams]) -> None:
    with pytest.raises(ValueError, match="side_topple: expected one of auto, paper, slender, got 'thin'"):
        pack_params(side_topple="thin")
