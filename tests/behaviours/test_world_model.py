"""PackParams: every value checked on construction, the optional side_topple defaults to auto."""

from __future__ import annotations

import pytest

from behaviours import world_model as wm
from skills.params import SideRotation
from tests.behaviours.fakes import params


def test_side_topple_defaults_to_auto_and_takes_the_named_rotations() -> None:
    assert params().side_topple is SideRotation.AUTO
    assert wm.OPTIONAL == {"side_topple": SideRotation.AUTO}
    chosen = params(side_topple="slender")
    assert chosen.side_topple is SideRotation.SLENDER
    assert chosen.to_json()["side_topple"] == "slender"
    assert wm.check_param("side_topple", "paper") is None


def test_a_bad_side_topple_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="side_topple: expected one of auto, paper, slender, got 'thin'"):
        params(side_topple="thin")
