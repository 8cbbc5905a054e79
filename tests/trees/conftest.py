"""Fixtures of the tree tests: a minimal valid parameter block and a writer of small tree files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

TREE_PARAMS = """params:
  use_contact: true
  contact_offset_m: 0.01
  grip_pressure: 0.8
  speed_scale: 1.0
  reorient_shoe: nearest_box
  preferred_side: outside
  max_retries_per_step: 2
  max_retries_per_pair: 4
  max_steps_per_pair: 12
  max_perception_failures: 2
"""

TreeWriter = Callable[..., Path]
"""``write_tree(body, params=TREE_PARAMS, name="t.yaml")``: a tree file of ``shoe_type: test`` in tmp_path."""


@pytest.fixture
def tree_params() -> str:
    """Every tree parameter, each valid: a test edits one to see the loader refuse it."""
    return TREE_PARAMS


@pytest.fixture
def write_tree(tmp_path: Path) -> TreeWriter:
    def write(body: str, params: str = TREE_PARAMS, name: str = "t.yaml") -> Path:
        path = tmp_path / name
        path.write_text("version: 1\nshoe_type: test\n" + params + body)
        return path

    return write
