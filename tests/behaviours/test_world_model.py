"""PackParams: every value checked on construction, the optional side_topple defaults to auto."""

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
    assert wm.OPTIONAL == {"side_topple": SideRotation.AUTO}
    chosen = pack_params(side_topple="slender")
    assert chosen.side_topple is SideRotation.SLENDER
    assert chosen.to_json()["side_topple"] == "slender"
    assert wm.check_param("side_topple", "paper") is None


def test_a_bad_side_topple_is_refused_by_name(pack_params: Callable[..., PackParams]) -> None:
    with pytest.raises(ValueError, match="side_topple: expected one of auto, paper, slender, got 'thin'"):
        pack_params(side_topple="thin")
