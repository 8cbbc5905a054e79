"""`cell tree show` renders shipped trees as ascii, dot, svg and png; the pictures are an outline a person can read."""

from __future__ import annotations

import argparse
import io
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import py_trees
import pytest
from PIL import Image
from py_trees.common import Status

from cell.commands import tree as tree_command
from trees.builder import load_and_build
from trees.layout import INDENT, KIND_MEANING, STATUS_MEANING, Kind, Rect, TreeLayout, font, layout_tree, node_kind
from trees.loader import available_trees
from trees.render import STATUS_COLOURS, draw_png, png_tree, render, svg_tree

if TYPE_CHECKING:
    from playwright.sync_api import Browser

SVG = "{http://www.w3.org/2000/svg}"
SCREEN_WIDTH = 1400


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    tree_command.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.func(args))


def ticked_tree() -> py_trees.behaviour.Behaviour:
    """A small tree ticked once: ``ok`` succeeded, ``no`` failed, ``busy`` runs, ``later`` was never ticked."""
    choose = py_trees.composites.Selector("Choose", memory=False, children=[
        py_trees.behaviours.Failure(name="no"), py_trees.behaviours.Running(name="busy"),
        py_trees.behaviours.Success(name="later")])
    root = py_trees.composites.Sequence("Root", memory=False, children=[py_trees.behaviours.Success(name="ok"),
                                                                        choose])
    root.tick_once()
    return root


def shipped_roots() -> list[py_trees.behaviour.Behaviour]:
    return [load_and_build(name)[1] for name in available_trees()]


def svg_texts(svg: ET.Element) -> list[str]:
    return [t.text or "" for t in svg.iter(f"{SVG}text")]


def test_ascii_shows_stages_and_conditions(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(["tree", "show", "sports"]) == 0
    out = capsys.readouterr().out
    for text in ("Safety guard", "Placement stage", "Pre-placement stage", "Pair placeable?", "Same sides?",
                 "Contact place", "use_contact=True"):
        assert text in out


def test_dot_is_py_trees_own_source() -> None:
    _, root = load_and_build("leather")
    dot = render(root, "dot")
    assert dot.startswith("digraph") and '"Placement stage"' in dot


def test_the_svg_parses_and_names_every_node_and_explains_each_symbol_it_uses() -> None:
    _, root = load_and_build("leather")
    svg = ET.fromstring(render(root, "svg"))
    nodes = list(svg.iter(f"{SVG}g"))
    node_groups = [g for g in nodes if g.get("class") == "node"]
    names = [t.text for g in node_groups for t in g.findall(f"{SVG}text[@class='name']")]
    assert names == [n.name for n in _preorder(root)]  # one box per node, in tick order, its name inside
    legend = next(g for g in nodes if g.get("class") == "legend")
    legend_texts = [t.text for t in legend.iter(f"{SVG}text")]
    used = {node_kind(n) for n in root.iterate()}
    assert {Kind.SEQUENCE, Kind.SELECTOR, Kind.DECORATOR, Kind.CONDITION, Kind.SKILL} <= used
    assert all(KIND_MEANING[k] in legend_texts for k in used)
    assert not any(text in legend_texts for text in STATUS_MEANING.values())  # no statuses drawn, none explained


@pytest.mark.parametrize("show_status", [False, True])
def test_every_shipped_tree_fits_a_screen_width_with_no_box_over_another(show_status: bool) -> None:
    for root in shipped_roots():
        layout = layout_tree(root, show_status=show_status)
        assert layout.width <= SCREEN_WIDTH, (root.name, layout.width)
        rects = [b.box for b in layout.boxes] + [layout.legend.frame]
        for i, a in enumerate(rects):
            assert not any(a.overlaps(b) for b in rects[i + 1:]), a
            assert a.right <= layout.width and a.bottom <= layout.height


def test_each_box_holds_its_symbol_its_whole_name_and_its_status_mark() -> None:
    measure = font()
    for show_status in (False, True):
        for box in layout_tree(ticked_tree() if show_status else shipped_roots()[0], show_status).boxes:
            assert box.box.contains(box.chip) and box.box.contains(box.text)
            assert box.text.width >= measure.getlength(box.name)  # the name, as the font draws it, fits
            assert box.chip.right <= box.text.x
            if show_status:
                assert box.mark is not None and box.box.contains(box.mark) and box.text.right <= box.mark.x
            else:
                assert box.mark is None


def test_children_sit_one_indent_right_below_their_parent_and_connectors_join_only_parent_to_child() -> None:
    for root in shipped_roots():
        layout = layout_tree(root)
        boxes = layout.boxes
        assert len(layout.connectors) == len(boxes) - 1
        for child in boxes[1:]:
            assert child.parent is not None
            parent = boxes[child.parent]
            assert child.box.x == pytest.approx(parent.box.x + INDENT) and child.box.y > parent.box.bottom
        for c in layout.connectors:
            parent, child = boxes[c.parent], boxes[c.child]
            assert child.parent == c.parent
            (x0, y0), *_, (x1, y1) = c.points
            assert parent.box.x < x0 < parent.box.right and y0 == pytest.approx(parent.box.bottom)
            assert x1 == pytest.approx(child.box.x) and child.box.y < y1 < child.box.bottom
        _assert_no_crossings(layout)


def _assert_no_crossings(layout: TreeLayout) -> None:
    """No connector runs through a box, and no two connectors cross (siblings share their parent's line)."""
    segments = [(c, a, b) for c in layout.connectors for a, b in zip(c.points, c.points[1:], strict=False)]
    for c, (ax, ay), (bx, by) in segments:
        assert ax == bx or ay == by  # elbows: vertical then horizontal
        line = Rect(min(ax, bx), min(ay, by), abs(bx - ax), abs(by - ay))
        for box in layout.boxes:
            inner = Rect(box.box.x + 0.5, box.box.y + 0.5, box.box.width - 1, box.box.height - 1)
            assert not _segment_hits(line, inner), (c, box.name)
    verticals = [(c, a, b) for c, a, b in segments if a[0] == b[0]]
    horizontals = [(c, a, b) for c, a, b in segments if a[1] == b[1]]
    for cv, (vx, vy0), (_, vy1) in verticals:
        for ch, (hx0, hy), (hx1, _) in horizontals:
            if cv is not ch:
                crosses = min(hx0, hx1) < vx < max(hx0, hx1) and min(vy0, vy1) < hy < max(vy0, vy1)
                assert not crosses, (cv, ch)


def _segment_hits(line: Rect, box: Rect) -> bool:
    return line.x <= box.right and box.x <= line.right and line.y <= box.bottom and box.y <= line.bottom


def test_statuses_colour_each_node_and_the_branch_to_the_tip_is_outlined_thick() -> None:
    root = ticked_tree()
    svg = ET.fromstring(svg_tree(root, show_status=True))
    groups = {g.findtext(f"{SVG}text[@class='name']"): g for g in svg.iter(f"{SVG}g") if g.get("class") == "node"}
    expected = {"Root": Status.RUNNING, "ok": Status.SUCCESS, "Choose": Status.RUNNING, "no": Status.FAILURE,
                "busy": Status.RUNNING, "later": Status.INVALID}
    for name, status in expected.items():
        group = groups[name]
        rect = group.find(f"{SVG}rect")
        assert rect is not None and group.get("data-status") == status.name
        assert rect.get("fill") == STATUS_COLOURS[status.name][0]
        on_branch = name in ("Root", "Choose", "busy")  # root.tip() is busy
        assert (float(rect.get("stroke-width", "0")) >= 3) is on_branch, name
    legend = svg_texts(svg)
    assert all(text in legend for text in STATUS_MEANING.values())


def test_the_png_is_the_layout_drawn_at_its_size_with_the_status_colours() -> None:
    root = ticked_tree()
    layout = layout_tree(root, show_status=True)
    image = Image.open(io.BytesIO(draw_png(layout)))
    assert image.format == "PNG" and image.size == (math.ceil(layout.width), math.ceil(layout.height))
    colours = {c for _, c in image.convert("RGB").getcolors(maxcolors=1 << 20) or []}
    for status in ("SUCCESS", "FAILURE", "RUNNING", "INVALID"):
        assert _rgb(STATUS_COLOURS[status][0]) in colours, status
    plain = Image.open(io.BytesIO(png_tree(root))).convert("RGB")
    plain_colours = {c for _, c in plain.getcolors(maxcolors=1 << 20) or []}
    assert _rgb(STATUS_COLOURS["SUCCESS"][0]) not in plain_colours  # without statuses, boxes take kind colours


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    return int(hex_colour[1:3], 16), int(hex_colour[3:5], 16), int(hex_colour[5:7], 16)


def test_show_png_needs_an_output_file_and_writes_a_picture(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(["tree", "show", "sports", "--format", "png"]) == 2
    assert "--output" in capsys.readouterr().err
    out = tmp_path / "sports.png"
    assert run_cli(["tree", "show", "sports", "--format", "png", "-o", str(out)]) == 0
    image = Image.open(out)
    assert image.format == "PNG" and image.size[0] <= SCREEN_WIDTH
    assert run_cli(["tree", "show", "sports", "--format", "png", "-o", str(tmp_path / "no" / "t.png")]) == 2
    assert f"cannot write {tmp_path / 'no' / 't.png'}" in capsys.readouterr().err


def test_show_svg_to_a_file(tmp_path: Path) -> None:
    out = tmp_path / "sports.svg"
    assert run_cli(["tree", "show", "sports", "--format", "svg", "-o", str(out)]) == 0
    assert "Placement stage" in svg_texts(ET.fromstring(out.read_text()))


def test_a_browser_draws_every_name_inside_its_box(tmp_path: Path, browser: Browser) -> None:
    """The SVG embeds the font the layout measured with, so in a browser each name ends inside its box."""
    page_file = tmp_path / "tree.svg"
    root = shipped_roots()[0]
    page_file.write_text(svg_tree(root))
    page = browser.new_page()
    try:
        page.goto(page_file.as_uri())
        page.evaluate("document.fonts.ready")
        spare = page.evaluate("""() => [...document.querySelectorAll('g.node')].map(g => {
            const box = g.querySelector('rect').getBBox(), name = g.querySelector('text.name').getBBox();
            return [name.x - box.x, box.x + box.width - (name.x + name.width)]; })""")
    finally:
        page.close()
    assert len(spare) == len(list(root.iterate()))
    assert all(left > 0 and right > 0 for left, right in spare), spare


def test_show_a_broken_file_exits_2_with_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nshoe_type: x\nparams: {}\nroot: {percieve: {name: P}}\n")
    assert run_cli(["tree", "show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:4: unknown behaviour 'percieve'" in err
    assert f"{bad}:3: params: missing parameter 'use_contact'" in err


def _preorder(node: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    return [node] + [n for child in node.children for n in _preorder(child)]
