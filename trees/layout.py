"""Where each node of a tree goes in a picture: an indented outline, as data, apart from any drawing.

The root sits at the top left; each child is one indent to the right, on its own row below its
parent, joined to it by an elbow that runs down the parent's left side. Rows follow the tick order
(depth first), so no connector can cross another and the picture grows in width only with depth.
The legend sits at the top right, beside the rows it spans (the top of a tree is its narrow part).
Every box is sized to its text, measured with the font Pillow ships (``ImageFont.load_default``),
so a PNG drawn from the layout looks the same on any machine and an SVG that embeds that font
(trees.render) does too. The legend's places are part of the layout.

trees.render draws a :class:`TreeLayout` as SVG or PNG; a live view (the HMI) may lay out the tree
here on each tick and draw it its own way, matching boxes to behaviours by ``node_id``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from functools import cache

import py_trees
from PIL import ImageFont

from behaviours.actions import SkillAction
from behaviours.conditions import Condition

FONT_SIZE = 13
ROW_H, ROW_GAP, INDENT, MARGIN = 24.0, 6.0, 24.0, 16.0
PAD, CHIP, MARK = 5.0, 16.0, 14.0  # inner padding; kind chip at the left; status mark at the right
TEXT_SLACK = 1.08  # room for a viewer that falls back to a wider sans-serif than the embedded font
ELBOW_X = PAD + CHIP / 2  # the connector runs down a parent at the centre of its chip
LEGEND_GAP, LEGEND_ROW, SWATCH = 36.0, 22.0, 28.0  # a status swatch is wider than a chip: fill and mark


class Kind(StrEnum):
    """What a node is, in py_trees' terms (and a robot skill apart from the other leaves)."""

    SEQUENCE = "sequence"
    SELECTOR = "selector"
    PARALLEL = "parallel"
    DECORATOR = "decorator"
    CONDITION = "condition"
    SKILL = "skill"
    ACTION = "action"


KIND_MEANING: dict[Kind, str] = {
    Kind.SEQUENCE: "Sequence: ticks its children in order, fails at the first that fails",
    Kind.SELECTOR: "Selector: tries its children in order, succeeds at the first that succeeds",
    Kind.PARALLEL: "Parallel: ticks all its children at once",
    Kind.DECORATOR: "Decorator: changes what its one child's result means",
    Kind.CONDITION: "Condition: checks the world model, succeeds or fails at once",
    Kind.SKILL: "Skill: runs a robot skill (skills/registry.py)",
    Kind.ACTION: "Action: another leaf (perceive, assess, give up, report)",
}

STATUS_MEANING: dict[str, str] = {
    "SUCCESS": "SUCCESS: the node succeeded",
    "FAILURE": "FAILURE: the node failed",
    "RUNNING": "RUNNING: the node is still working",
    "INVALID": "INVALID: not ticked (or stopped)",
}
BRANCH_MEANING = "thick outline: the branch ticked last (root to tip)"


def node_kind(node: py_trees.behaviour.Behaviour) -> Kind:
    """The node's kind (py_trees' composites and decorators; our conditions and skill leaves)."""
    if isinstance(node, py_trees.composites.Sequence):
        return Kind.SEQUENCE
    if isinstance(node, py_trees.composites.Selector):
        return Kind.SELECTOR
    if isinstance(node, py_trees.composites.Parallel):
        return Kind.PARALLEL
    if isinstance(node, py_trees.decorators.Decorator):
        return Kind.DECORATOR
    if isinstance(node, Condition):
        return Kind.CONDITION
    return Kind.SKILL if isinstance(node, SkillAction) else Kind.ACTION


@cache
def font(size: int = FONT_SIZE) -> ImageFont.FreeTypeFont:
    """The scalable font Pillow ships (Pillow >= 10.1); every width here is measured with it."""
    loaded = ImageFont.load_default(size=size)
    if not isinstance(loaded, ImageFont.FreeTypeFont):
        raise RuntimeError("Pillow has no scalable default font (needs Pillow >= 10.1 built with FreeType)")
    return loaded


def text_width(text: str, size: int = FONT_SIZE) -> float:
    """Width in pixels of ``text`` in :func:`font`."""
    return float(font(size).getlength(text))


def baseline(top: float, height: float, size: int = FONT_SIZE) -> float:
    """The baseline that centres capital letters vertically in a band ``top``..``top + height``."""
    _, cap_top, _, _ = font(size).getbbox("H", anchor="ls")
    return top + (height - cap_top) / 2  # cap_top is negative: the cap height above the baseline


@dataclass(frozen=True)
class Rect:
    x: float
    y: float
    width: float
    height: float

    @property
    def right(self) -> float:
        return self.x + self.width

    @property
    def bottom(self) -> float:
        return self.y + self.height

    def overlaps(self, other: Rect) -> bool:
        return (self.x < other.right and other.x < self.right and self.y < other.bottom and other.y < self.bottom)

    def contains(self, other: Rect) -> bool:
        return (self.x <= other.x and other.right <= self.right and self.y <= other.y and other.bottom <= self.bottom)


@dataclass(frozen=True)
class NodeBox:
    """One node's box: ``chip`` holds the kind symbol, ``text`` the name, ``mark`` the status (if shown)."""

    index: int
    node_id: str
    name: str
    kind: Kind
    depth: int
    parent: int | None
    box: Rect
    chip: Rect
    text: Rect
    text_baseline: float
    mark: Rect | None
    status: str | None
    on_branch: bool


@dataclass(frozen=True)
class Connector:
    """An elbow from a parent's left side down to a child's left edge (points top to bottom, then right)."""

    parent: int
    child: int
    points: tuple[tuple[float, float], ...]
    on_branch: bool


@dataclass(frozen=True)
class LegendEntry:
    """One line of the legend: a kind chip or a status swatch (or a branch sample), and its meaning."""

    sample: Rect
    kind: Kind | None
    status: str | None
    branch: bool
    text: str
    text_x: float
    text_baseline: float


@dataclass(frozen=True)
class Legend:
    frame: Rect
    title: str
    title_x: float
    title_baseline: float
    entries: tuple[LegendEntry, ...]


@dataclass(frozen=True)
class TreeLayout:
    title: str
    width: float
    height: float
    boxes: tuple[NodeBox, ...]
    connectors: tuple[Connector, ...]
    legend: Legend
    show_status: bool


def layout_tree(root: py_trees.behaviour.Behaviour, show_status: bool = False) -> TreeLayout:
    """The outline layout of the tree under ``root``; with ``show_status`` each box carries its status
    (``SUCCESS``, ``FAILURE``, ``RUNNING``, ``INVALID``) and the branch from the root to ``root.tip()``
    is marked."""
    branch = running_branch(root) if show_status else set()
    order: list[tuple[py_trees.behaviour.Behaviour, int, int | None]] = []

    def visit(node: py_trees.behaviour.Behaviour, depth: int, parent: int | None) -> None:
        index = len(order)
        order.append((node, depth, parent))
        for child in node.children:
            visit(child, depth + 1, index)

    visit(root, 0, None)
    boxes = [_box(i, node, depth, parent, show_status, branch) for i, (node, depth, parent) in enumerate(order)]
    connectors = tuple(_connector(boxes[b.parent], b) for b in boxes if b.parent is not None)
    kinds = sorted({b.kind for b in boxes}, key=list(Kind).index)
    legend = _legend(0.0, MARGIN, kinds, show_status)  # its height decides where it fits
    beside = [b.box.right for b in boxes if b.box.y < legend.frame.bottom]  # the rows the legend spans
    legend = _legend(max(beside) + LEGEND_GAP, MARGIN, kinds, show_status)
    tree_right = max(b.box.right for b in boxes)
    tree_bottom = max(b.box.bottom for b in boxes)
    width = max(tree_right, legend.frame.right) + MARGIN
    height = max(tree_bottom, legend.frame.bottom) + MARGIN
    return TreeLayout(root.name, width, height, tuple(boxes), connectors, legend, show_status)


def running_branch(root: py_trees.behaviour.Behaviour) -> set[str]:
    """The ids of the nodes from the root down to its tip (empty when nothing was ticked)."""
    node = root.tip()
    ids: set[str] = set()
    while node is not None:
        ids.add(str(node.id))
        node = node.parent
    return ids


def _box(index: int, node: py_trees.behaviour.Behaviour, depth: int, parent: int | None, show_status: bool,
         branch: set[str]) -> NodeBox:
    x = MARGIN + depth * INDENT
    y = MARGIN + index * (ROW_H + ROW_GAP)
    chip = Rect(x + PAD, y + (ROW_H - CHIP) / 2, CHIP, CHIP)
    text = Rect(chip.right + PAD, y, text_width(node.name) * TEXT_SLACK, ROW_H)
    mark = Rect(text.right + PAD, y + (ROW_H - MARK) / 2, MARK, MARK) if show_status else None
    right = (mark.right if mark is not None else text.right) + PAD
    return NodeBox(index=index, node_id=str(node.id), name=node.name, kind=node_kind(node), depth=depth,
                   parent=parent, box=Rect(x, y, right - x, ROW_H), chip=chip, text=text,
                   text_baseline=baseline(y, ROW_H), mark=mark,
                   status=node.status.name if show_status else None, on_branch=str(node.id) in branch)


def _connector(parent: NodeBox, child: NodeBox) -> Connector:
    x = parent.box.x + ELBOW_X
    mid = child.box.y + child.box.height / 2
    return Connector(parent.index, child.index, ((x, parent.box.bottom), (x, mid), (child.box.x, mid)),
                     parent.on_branch and child.on_branch)


def _legend(x: float, y: float, kinds: list[Kind], show_status: bool) -> Legend:
    rows: list[tuple[Kind | None, str | None, bool, str]] = [(k, None, False, KIND_MEANING[k]) for k in kinds]
    if show_status:
        rows += [(None, s, False, text) for s, text in STATUS_MEANING.items()]
        rows.append((None, None, True, BRANCH_MEANING))
    top = y + PAD + LEGEND_ROW  # the title's row
    entries = []
    for i, (kind, status, branch, text) in enumerate(rows):
        row_y = top + i * LEGEND_ROW
        sample = Rect(x + 2 * PAD, row_y + (LEGEND_ROW - CHIP) / 2, CHIP if kind is not None else SWATCH, CHIP)
        text_x = x + 2 * PAD + (SWATCH if show_status else CHIP) + PAD
        entries.append(LegendEntry(sample, kind, status, branch, text, text_x, baseline(row_y, LEGEND_ROW)))
    title = "Legend: box colour = status, chip = kind" if show_status else "Legend: chip and box colour = kind"
    widest = max([2 * PAD + text_width(title) * TEXT_SLACK] + [(e.text_x - x) + text_width(e.text) * TEXT_SLACK
                                                      for e in entries])
    frame = Rect(x, y, widest + 3 * PAD, top + len(rows) * LEGEND_ROW + PAD - y)
    return Legend(frame, title, x + 2 * PAD, baseline(y + PAD, LEGEND_ROW), tuple(entries))
