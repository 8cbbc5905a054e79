"""The packing tree's live status as data, and when it is worth sending: what the HMI and an MCAP recording show.

:func:`tree_status` is the ``shoepack.tree_status/1`` object (docs/hmi.md): every node in pre-order
with its kind, status, parent and whether it is on the running branch. :class:`TreeChanges` decides
when a publisher sends it: the runtime reports every tick (every few ms while a skill runs), but a
tree is sent only when a status changed, at most every ``period_s``, and never held back at the
pair's end (the last tick says how the tree ended) or after a skill.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import py_trees

from trees.layout import node_kind, running_branch

TREE_SCHEMA = "shoepack.tree_status/1"
TREE_PERIOD_S = 0.1
"""Shortest time between two tree samples sent from ticks."""


def tree_status(root: py_trees.behaviour.Behaviour) -> dict[str, Any]:
    """The ``shoepack.tree_status/1`` object of a tree: nodes in pre-order, each with its parent's index.

    ``on_branch`` marks the running branch: the nodes from the root to the running leaf (``tip``).
    """
    tip = root.tip()
    branch = running_branch(root)
    nodes: list[dict[str, Any]] = []

    def walk(behaviour: py_trees.behaviour.Behaviour, parent: int | None, depth: int) -> None:
        index = len(nodes)
        nodes.append({"name": behaviour.name, "type": type(behaviour).__name__, "kind": node_kind(behaviour).value,
                      "status": behaviour.status.value, "parent": parent, "depth": depth,
                      "on_branch": str(behaviour.id) in branch})
        for child in behaviour.children:
            walk(child, index, depth + 1)

    walk(root, None, 0)
    return {"schema": TREE_SCHEMA, "root": root.name, "status": root.status.value,
            "tip": None if tip is None else tip.name, "nodes": nodes}


def statuses(root: py_trees.behaviour.Behaviour) -> tuple[str, ...]:
    """Every node's status in pre-order: what "the tree changed" compares."""
    def walk(node: py_trees.behaviour.Behaviour) -> Iterator[str]:
        yield node.status.value
        for child in node.children:
            yield from walk(child)
    return tuple(walk(root))


class TreeChanges:
    """Whether a tree's status is worth sending now (see module docstring); not thread-safe: one caller."""

    def __init__(self, period_s: float = TREE_PERIOD_S) -> None:
        self.period_s = period_s
        self._seen: tuple[str, ...] = ()
        self._sent_at = -float("inf")

    def due(self, root: py_trees.behaviour.Behaviour) -> bool:
        """After a tick: True (and counted as sent) when a status changed and the period passed or the tree ended."""
        ended = root.status is not py_trees.common.Status.RUNNING
        if not ended and time.monotonic() - self._sent_at < self.period_s:
            return False
        now = statuses(root)
        if now == self._seen:
            return False
        self.sent(root, now)
        return True

    def sent(self, root: py_trees.behaviour.Behaviour, now: tuple[str, ...] | None = None) -> None:
        """The tree was sent regardless (after a skill): the next tick compares with it."""
        self._seen = statuses(root) if now is None else now
        self._sent_at = time.monotonic()
