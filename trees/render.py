"""Render a built tree as text (ascii), Graphviz source (dot) or a picture (svg, png).

The pictures draw the outline layout of trees.layout: one box per node with its kind's symbol and
its name inside, elbow connectors, and a legend. The SVG embeds the font the layout measured with
(Pillow's own, 13 kB), so a browser draws it as the PNG is drawn; the symbols are drawn as shapes,
not characters, for that font has none. The dot source is py_trees' own and can be fed to
``dot -Tpng`` where Graphviz is installed.
"""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass
from html import escape

import py_trees
from PIL import Image, ImageDraw

from trees.layout import FONT_SIZE, Kind, NodeBox, Rect, TreeLayout, baseline, font, layout_tree

TEXT_FORMATS: tuple[str, ...] = ("ascii", "dot", "svg")
FORMATS: tuple[str, ...] = (*TEXT_FORMATS, "png")
FONT_FAMILY = "ShoepackAileron, Aileron, 'Liberation Sans', Arial, Helvetica, sans-serif"

KIND_COLOURS: dict[Kind, tuple[str, str]] = {  # kind -> (chip, box tint); py_trees' dot colours, softened
    Kind.SEQUENCE: ("#ffb347", "#fff1dc"), Kind.SELECTOR: ("#5fd3e6", "#e1f7fb"),
    Kind.PARALLEL: ("#ffd84d", "#fff9dc"), Kind.DECORATOR: ("#c3c6ea", "#f1f2fb"),
    Kind.CONDITION: ("#e6e6e6", "#fafafa"), Kind.SKILL: ("#9cc8f2", "#e8f2fc"),
    Kind.ACTION: ("#c8c8c8", "#f4f4f4"),
}
STATUS_COLOURS: dict[str, tuple[str, str]] = {  # status -> (box fill, outline and mark)
    "SUCCESS": ("#b6e3b0", "#2e7d32"), "FAILURE": ("#f4b0ae", "#c62828"),
    "RUNNING": ("#ffd36b", "#e65100"), "INVALID": ("#e3e3e3", "#8a8a8a"),
}
INK, EDGE, BRANCH_INK = "#222222", "#8a8a8a", "#1a1a1a"
BRANCH_WIDTH = 3.0


def render(root: py_trees.behaviour.Behaviour, fmt: str, show_status: bool = False) -> str:
    """The tree in a text format (one of :data:`TEXT_FORMATS`); raises ValueError for another format
    (``png`` is binary: :func:`png_tree`)."""
    if fmt == "ascii":
        return py_trees.display.ascii_tree(root, show_status=show_status)
    if fmt == "dot":
        return str(py_trees.display.dot_tree(root).to_string())
    if fmt == "svg":
        return svg_tree(root, show_status=show_status)
    if fmt == "png":
        raise ValueError("png is a binary format: use png_tree() and write the bytes to a file")
    raise ValueError(f"unknown format {fmt!r} (choose from {', '.join(FORMATS)})")


def svg_tree(root: py_trees.behaviour.Behaviour, show_status: bool = False) -> str:
    """A standalone SVG picture of the tree (statuses coloured with ``show_status``)."""
    return draw_svg(layout_tree(root, show_status=show_status))


def png_tree(root: py_trees.behaviour.Behaviour, show_status: bool = False) -> bytes:
    """The same picture as :func:`svg_tree`, as PNG bytes of the layout's size."""
    return draw_png(layout_tree(root, show_status=show_status))


# ------------------------------------------------------------------------------ symbols as shapes

Point = tuple[float, float]


@dataclass(frozen=True)
class Stroke:
    """A polyline in the unit square of a chip (closed when its last point is its first)."""

    points: tuple[Point, ...]


@dataclass(frozen=True)
class Solid:
    """A filled polygon in the unit square."""

    points: tuple[Point, ...]


@dataclass(frozen=True)
class Circle:
    centre: Point
    radius: float
    filled: bool


@dataclass(frozen=True)
class Glyph:
    """A character the font has, centred in the square."""

    text: str


Shape = Stroke | Solid | Circle | Glyph
_ARROW_HEAD = ((0.55, 0.24), (0.9, 0.5), (0.55, 0.76))
ICONS: dict[Kind, tuple[Shape, ...]] = {  # the symbols of the BT literature: → ? ⇉ ◇ ○ ▶ ■
    Kind.SEQUENCE: (Stroke(((0.12, 0.5), (0.66, 0.5))), Solid(_ARROW_HEAD)),
    Kind.SELECTOR: (Glyph("?"),),
    Kind.PARALLEL: (Stroke(((0.1, 0.3), (0.66, 0.3))), Solid(((0.58, 0.12), (0.9, 0.3), (0.58, 0.48))),
                    Stroke(((0.1, 0.7), (0.66, 0.7))), Solid(((0.58, 0.52), (0.9, 0.7), (0.58, 0.88)))),
    Kind.DECORATOR: (Stroke(((0.5, 0.1), (0.9, 0.5), (0.5, 0.9), (0.1, 0.5), (0.5, 0.1))),),
    Kind.CONDITION: (Circle((0.5, 0.5), 0.3, filled=False),),
    Kind.SKILL: (Solid(((0.3, 0.16), (0.84, 0.5), (0.3, 0.84))),),
    Kind.ACTION: (Solid(((0.27, 0.27), (0.73, 0.27), (0.73, 0.73), (0.27, 0.73))),),
}
MARKS: dict[str, tuple[Shape, ...]] = {  # py_trees' status marks: ✓ ✕ * -
    "SUCCESS": (Stroke(((0.16, 0.55), (0.42, 0.8), (0.86, 0.22))),),
    "FAILURE": (Stroke(((0.2, 0.2), (0.8, 0.8))), Stroke(((0.8, 0.2), (0.2, 0.8)))),
    "RUNNING": (Circle((0.5, 0.5), 0.32, filled=True),),
    "INVALID": (Stroke(((0.2, 0.5), (0.8, 0.5))),),
}
ICON_LINE = 1.6


def _at(rect: Rect, p: Point) -> Point:
    return rect.x + p[0] * rect.width, rect.y + p[1] * rect.height


def _box_style(box: NodeBox) -> tuple[str, str, float]:
    """Fill, outline colour and outline width of a node's box."""
    if box.status is None:
        return KIND_COLOURS[box.kind][1], "#555555", 1.0
    fill, ink = STATUS_COLOURS[box.status]
    return (fill, BRANCH_INK, BRANCH_WIDTH) if box.on_branch else (fill, ink, 1.2)


def _radius(box: NodeBox) -> float:
    return box.box.height / 2 if box.kind is Kind.CONDITION else 4.0


# ------------------------------------------------------------------------------ SVG


def draw_svg(layout: TreeLayout) -> str:
    """The layout as a standalone SVG document (the font embedded, no external reference)."""
    ttf = base64.b64encode(font(FONT_SIZE).font_bytes).decode("ascii")
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{layout.width:.0f}" height="{layout.height:.0f}" '
           f'viewBox="0 0 {layout.width:.0f} {layout.height:.0f}" font-family="{FONT_FAMILY}" '
           f'font-size="{FONT_SIZE}">',
           f"<title>{escape(layout.title)}</title>",
           f"<style>@font-face {{ font-family: ShoepackAileron; src: url(data:font/ttf;base64,{ttf}); }}</style>",
           '<rect width="100%" height="100%" fill="#ffffff"/>']
    for c in sorted(layout.connectors, key=lambda c: c.on_branch):  # the branch drawn over the rest
        points = " ".join(f"{x:.1f},{y:.1f}" for x, y in c.points)
        colour, width = (BRANCH_INK, 2.5) if c.on_branch else (EDGE, 1.2)
        out.append(f'<polyline points="{points}" fill="none" stroke="{colour}" stroke-width="{width}" '
                   f'data-parent="{c.parent}" data-child="{c.child}"/>')
    for box in layout.boxes:
        out.extend(_svg_box(box))
    out.extend(_svg_legend(layout))
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _svg_box(box: NodeBox) -> list[str]:
    fill, ink, width = _box_style(box)
    chip = KIND_COLOURS[box.kind][0]
    status = f", {box.status}" if box.status is not None else ""
    b = box.box
    lines = [f'<g class="node" data-index="{box.index}" data-node-id="{box.node_id}" data-kind="{box.kind}"'
             + (f' data-status="{box.status}"' if box.status is not None else "")
             + (' data-on-branch="true"' if box.on_branch else "") + ">",
             f"<title>{escape(box.name)} ({box.kind}{status})</title>",
             f'<rect x="{b.x:.1f}" y="{b.y:.1f}" width="{b.width:.1f}" height="{b.height:.1f}" rx="{_radius(box):.1f}" '
             f'fill="{fill}" stroke="{ink}" stroke-width="{width}"/>',
             _svg_chip(box.chip, chip)]
    lines += _svg_shapes(ICONS[box.kind], box.chip, INK)
    lines.append(f'<text class="name" x="{box.text.x:.1f}" y="{box.text_baseline:.1f}" fill="{INK}">'
                 f"{escape(box.name)}</text>")
    if box.mark is not None and box.status is not None:
        lines += _svg_shapes(MARKS[box.status], box.mark, STATUS_COLOURS[box.status][1])
    lines.append("</g>")
    return lines


def _svg_chip(rect: Rect, fill: str) -> str:
    return (f'<rect x="{rect.x:.1f}" y="{rect.y:.1f}" width="{rect.width:.1f}" height="{rect.height:.1f}" rx="3" '
            f'fill="{fill}" stroke="#666666" stroke-width="0.8"/>')


def _svg_shapes(shapes: tuple[Shape, ...], rect: Rect, colour: str) -> list[str]:
    out = []
    for shape in shapes:
        if isinstance(shape, Glyph):
            x = rect.x + rect.width / 2
            y = baseline(rect.y, rect.height)
            out.append(f'<text class="symbol" x="{x:.1f}" y="{y:.1f}" text-anchor="middle" fill="{colour}">'
                       f"{escape(shape.text)}</text>")
        elif isinstance(shape, Circle):
            (cx, cy), r = _at(rect, shape.centre), shape.radius * rect.width
            paint = f'fill="{colour}"' if shape.filled else f'fill="none" stroke="{colour}" stroke-width="{ICON_LINE}"'
            out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="{r:.1f}" {paint}/>')
        else:
            points = " ".join(f"{x:.1f},{y:.1f}" for x, y in (_at(rect, p) for p in shape.points))
            if isinstance(shape, Solid):
                out.append(f'<polygon points="{points}" fill="{colour}"/>')
            else:
                out.append(f'<polyline points="{points}" fill="none" stroke="{colour}" stroke-width="{ICON_LINE}" '
                           'stroke-linecap="round" stroke-linejoin="round"/>')
    return out


def _svg_legend(layout: TreeLayout) -> list[str]:
    legend = layout.legend
    f = legend.frame
    out = ['<g class="legend">',
           f'<rect x="{f.x:.1f}" y="{f.y:.1f}" width="{f.width:.1f}" height="{f.height:.1f}" rx="4" '
           'fill="#fafafa" stroke="#bbbbbb"/>',
           f'<text x="{legend.title_x:.1f}" y="{legend.title_baseline:.1f}" fill="{INK}" font-weight="bold">'
           f"{escape(legend.title)}</text>"]
    for entry in legend.entries:
        s = entry.sample
        if entry.kind is not None:
            out.append(_svg_chip(s, KIND_COLOURS[entry.kind][0]))
            out += _svg_shapes(ICONS[entry.kind], s, INK)
        elif entry.status is not None:
            fill, ink = STATUS_COLOURS[entry.status]
            out.append(f'<rect x="{s.x:.1f}" y="{s.y:.1f}" width="{s.width:.1f}" height="{s.height:.1f}" rx="3" '
                       f'fill="{fill}" stroke="{ink}" stroke-width="1.2"/>')
            out += _svg_shapes(MARKS[entry.status], _mark_in(s), ink)
        else:
            out.append(f'<rect x="{s.x:.1f}" y="{s.y:.1f}" width="{s.width:.1f}" height="{s.height:.1f}" rx="3" '
                       f'fill="#ffffff" stroke="{BRANCH_INK}" stroke-width="{BRANCH_WIDTH}"/>')
        out.append(f'<text x="{entry.text_x:.1f}" y="{entry.text_baseline:.1f}" fill="{INK}">'
                   f"{escape(entry.text)}</text>")
    out.append("</g>")
    return out


def _mark_in(sample: Rect) -> Rect:
    """Where a status swatch in the legend shows its mark: the right end, as in a node's box."""
    side = sample.height - 2
    return Rect(sample.right - side - 1, sample.y + 1, side, side)


# ------------------------------------------------------------------------------ PNG

SUPERSAMPLE = 2  # drawn at twice the size and scaled down: smooth edges (Pillow's shapes are not antialiased)


def draw_png(layout: TreeLayout) -> bytes:
    """The layout as PNG bytes, ``layout.width`` x ``layout.height`` pixels (rounded up)."""
    size = (int(layout.width + 0.999), int(layout.height + 0.999))
    image = Image.new("RGB", (size[0] * SUPERSAMPLE, size[1] * SUPERSAMPLE), "#ffffff")
    pen = _Pen(ImageDraw.Draw(image), SUPERSAMPLE)
    for c in sorted(layout.connectors, key=lambda c: c.on_branch):
        colour, width = (BRANCH_INK, 2.5) if c.on_branch else (EDGE, 1.2)
        pen.polyline(c.points, colour, width)
    for box in layout.boxes:
        fill, ink, width = _box_style(box)
        pen.rect(box.box, fill, ink, width, _radius(box))
        pen.rect(box.chip, KIND_COLOURS[box.kind][0], "#666666", 0.8, 3)
        pen.shapes(ICONS[box.kind], box.chip, INK)
        pen.text(box.text.x, box.text_baseline, box.name)
        if box.mark is not None and box.status is not None:
            pen.shapes(MARKS[box.status], box.mark, STATUS_COLOURS[box.status][1])
    legend = layout.legend
    pen.rect(legend.frame, "#fafafa", "#bbbbbb", 1.0, 4)
    pen.text(legend.title_x, legend.title_baseline, legend.title, bold=True)
    for entry in legend.entries:
        s = entry.sample
        if entry.kind is not None:
            pen.rect(s, KIND_COLOURS[entry.kind][0], "#666666", 0.8, 3)
            pen.shapes(ICONS[entry.kind], s, INK)
        elif entry.status is not None:
            fill, ink = STATUS_COLOURS[entry.status]
            pen.rect(s, fill, ink, 1.2, 3)
            pen.shapes(MARKS[entry.status], _mark_in(s), ink)
        else:
            pen.rect(s, "#ffffff", BRANCH_INK, BRANCH_WIDTH, 3)
        pen.text(entry.text_x, entry.text_baseline, entry.text)
    out = io.BytesIO()
    image.resize(size, Image.Resampling.LANCZOS).save(out, format="PNG")
    return out.getvalue()


class _Pen:
    """Pillow drawing in layout coordinates, scaled by ``k``."""

    def __init__(self, draw: ImageDraw.ImageDraw, k: int) -> None:
        self.draw = draw
        self.k = k
        self.font = font(FONT_SIZE * k)

    def _xy(self, points: tuple[Point, ...] | list[Point]) -> list[tuple[float, float]]:
        return [(x * self.k, y * self.k) for x, y in points]

    def _w(self, width: float) -> int:
        return max(1, round(width * self.k))

    def polyline(self, points: tuple[Point, ...] | list[Point], colour: str, width: float) -> None:
        self.draw.line(self._xy(points), fill=colour, width=self._w(width), joint="curve")

    def rect(self, r: Rect, fill: str, outline: str, width: float, radius: float) -> None:
        k = self.k
        self.draw.rounded_rectangle((r.x * k, r.y * k, r.right * k, r.bottom * k), radius=radius * k, fill=fill,
                                    outline=outline, width=self._w(width))

    def text(self, x: float, y: float, text: str, colour: str = INK, anchor: str = "ls", bold: bool = False) -> None:
        self.draw.text((x * self.k, y * self.k), text, font=self.font, fill=colour, anchor=anchor,
                       stroke_width=1 if bold else 0, stroke_fill=colour)

    def shapes(self, shapes: tuple[Shape, ...], rect: Rect, colour: str) -> None:
        for shape in shapes:
            if isinstance(shape, Glyph):
                self.text(rect.x + rect.width / 2, baseline(rect.y, rect.height), shape.text, colour, anchor="ms")
            elif isinstance(shape, Circle):
                (cx, cy), r = _at(rect, shape.centre), shape.radius * rect.width
                box = ((cx - r) * self.k, (cy - r) * self.k, (cx + r) * self.k, (cy + r) * self.k)
                if shape.filled:
                    self.draw.ellipse(box, fill=colour)
                else:
                    self.draw.ellipse(box, outline=colour, width=self._w(ICON_LINE))
            elif isinstance(shape, Solid):
                self.draw.polygon(self._xy([_at(rect, p) for p in shape.points]), fill=colour)
            else:
                self.polyline([_at(rect, p) for p in shape.points], colour, ICON_LINE)
