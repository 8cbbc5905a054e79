"""`cell run --record DIR` writes a replay of each pair: a self-contained player page and a GIF."""

from __future__ import annotations

import base64
import io
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import py_trees
import pytest
from PIL import Image, ImageSequence

from cell.cli import main
from cell.station import shipped_weights
from cell.tools.pair_replay import (
    CAPTION_SIZE,
    GIF_STEP_MS,
    PairRecording,
    TreeSnapshot,
    replay_steps,
    step_line,
    write_replay,
)
from trees.render import svg_tree

if TYPE_CHECKING:
    from playwright.sync_api import Browser

SVG = "{http://www.w3.org/2000/svg}"
MARKER = (230, 40, 40)


def replay_data(html: str) -> dict[str, Any]:
    """The player's data: the JSON the page's script plays."""
    found = re.search(r'<script id="replay-data" type="application/json">(.*?)</script>', html, re.S)
    assert found is not None, "the page carries its data"
    data: dict[str, Any] = json.loads(found.group(1))
    return data


def decoded(uri: str) -> Image.Image:
    head, _, payload = uri.partition(",")
    assert head in ("data:image/jpeg;base64", "data:image/png;base64"), head
    return Image.open(io.BytesIO(base64.b64decode(payload)))


def gif_frames(path: Path) -> int:
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        return sum(1 for _ in ImageSequence.Iterator(gif))


def ticked_tree(runs: str) -> py_trees.behaviour.Behaviour:
    root = py_trees.composites.Sequence("Pack", memory=False, children=[
        py_trees.behaviours.Success(name="Perceive"), py_trees.behaviours.Running(name=runs)])
    root.tick_once()
    return root


def noisy_frame(path: Path, seed: int) -> Path:
    """A camera-like frame (noise, as the simulator's floor) with one small keypoint disc of MARKER."""
    rng = np.random.default_rng(seed)
    pixels = rng.integers(60, 200, size=(120, 480, 3), dtype=np.uint8)
    pixels[50:56, 70:76] = MARKER
    Image.fromarray(pixels).save(path)
    return path


@pytest.fixture
def recording(tmp_path: Path) -> tuple[PairRecording, dict[str, Any]]:
    """A pair of three skills, the second held and resumed, as a recorder keeps it: four frames (one
    before each skill, one at the end), a tree snapshot per skill and a section picture for the topple."""
    folder = tmp_path / "pair-004"
    folder.mkdir()
    frames = [noisy_frame(folder / f"perceive-{i:02d}.png", i) for i in range(1, 5)]
    skills = [("topple_top", "success"), ("place_first", "execution_failure"), ("place_first", "success")]
    snapshots = []
    for i, (skill, result) in enumerate(skills, start=1):
        svg = folder / f"tree-{i:02d}.svg"
        svg.write_text(svg_tree(ticked_tree(f"Run {skill}"), show_status=True))
        snapshots.append(TreeSnapshot(f"{skill}: {result}", svg, frames_before=i))
    section = folder / "section-01-topple_top.png"
    Image.new("RGB", (90, 30), "#336699").save(section)
    snapshots[0] = TreeSnapshot(snapshots[0].label, snapshots[0].svg, 1, section)
    steps = [{"skill": "topple_top", "result": "success", "message": "topple_top", "shoe_state": "top",
              "goal": "achieved"},
             {"skill": "place_first", "result": "execution_failure",
              "message": "the arm stopped: a protective stop during the carry over the box rim", "shoe_state": "side-inside"},
             {"skill": "hold", "result": "held", "message": "hold by the operator", "shoe_state": None},
             {"skill": "resume", "result": "resumed", "message": "the same pair resumed after 2.0 s held",
              "shoe_state": None},
             {"skill": "place_first", "result": "success", "message": "place_first", "shoe_state": "side-inside"}]
    summary = {"success": False, "combo": "top+side", "shoe": "sports", "seed": 7, "steps": steps,
               "failure": "the tree ended but the simulator's checks fail", "robot_time_s": 12.5,
               "toppling_count": 1, "retries": 1}
    return PairRecording(folder, frames, snapshots), summary


def test_each_summary_step_gets_the_frames_around_it_its_tree_and_its_section(
        recording: tuple[PairRecording, dict[str, Any]]) -> None:
    rec, summary = recording
    steps = replay_steps(summary, rec)
    assert [s.skill for s in steps] == [s["skill"] for s in summary["steps"]]
    first, failed, held, resumed, placed = steps
    assert (first.before, first.after, first.tree, first.section) == (rec.frames[0], rec.frames[1],
                                                                      rec.snapshots[0].svg, rec.snapshots[0].section)
    assert (failed.before, failed.after, failed.tree, failed.section) == (rec.frames[1], rec.frames[2],
                                                                          rec.snapshots[1].svg, None)
    for entry in (held, resumed):  # the runtime's own entries: no snapshot of their own, the last one shown
        assert entry.tree == rec.snapshots[1].svg and entry.after is None and entry.before == rec.frames[2]
    assert (placed.before, placed.after, placed.tree) == (rec.frames[2], rec.frames[3], rec.snapshots[2].svg)
    assert "the arm stopped" in failed.line and "execution_failure" in failed.line
    assert step_line(summary["steps"][0]) == "topple_top: success, goal achieved, shoe top"  # message = skill: left out


def test_the_page_plays_every_step_from_what_it_embeds(recording: tuple[PairRecording, dict[str, Any]]) -> None:
    rec, summary = recording
    html_path, _ = write_replay(rec, summary)
    html = html_path.read_text()
    assert html_path == rec.folder / "replay.html" and "pair-004" in html
    assert not re.search(r'(?:src|href)\s*=\s*["\'](?!data:)', html), "nothing is fetched from outside the file"
    assert "<link" not in html and "<script src" not in html
    data = replay_data(html)
    assert len(data["steps"]) == len(summary["steps"]) == html.count('<li class="step')
    assert data["success"] is False and "not packed" in data["outcome"]
    frames = [decoded(uri) for uri in data["images"]]
    assert sum(f.format == "JPEG" for f in frames) == len(rec.frames)  # each frame embedded once
    assert any(f.format == "PNG" and f.size == (90, 30) for f in frames)  # the section picture
    for step, original in zip(data["steps"], replay_steps(summary, rec), strict=True):
        assert step["line"] == original.line
        if original.before is not None:
            assert decoded(data["images"][step["before"]]).size == Image.open(original.before).size
    trees = [ET.fromstring(svg) for svg in data["trees"]]
    assert len(trees) == len(rec.snapshots)
    names = [t.text for t in trees[0].iter(f"{SVG}text") if t.get("class") == "name"]
    assert names == ["Pack", "Perceive", "Run topple_top"]
    tones = [s["tone"] for s in data["steps"]]
    assert tones == ["ok", "bad", "note", "note", "ok"]  # executed; failed; the runtime's hold and resume


def test_the_gif_shows_each_step_then_the_outcome_with_the_keypoint_colours_intact(
        recording: tuple[PairRecording, dict[str, Any]]) -> None:
    rec, summary = recording
    _, gif_path = write_replay(rec, summary, marker_colours=[MARKER])
    assert gif_path is not None
    assert gif_frames(gif_path) == len(summary["steps"]) + 1
    with Image.open(gif_path) as gif:
        pictures = [(frame.convert("RGB"), frame.info["duration"]) for frame in ImageSequence.Iterator(gif)]
    width, height = Image.open(rec.frames[0]).size
    for picture, _ in pictures:
        assert picture.size[0] == width and picture.size[1] > height  # the caption below the frame
        assert picture.getpixel((72, 52)) == MARKER
    long_caption = np.asarray(pictures[1][0])[height:]  # step 2's message takes two lines, step 1's one
    inked_rows = np.nonzero((long_caption.max(axis=2) < 80).any(axis=1))[0]
    assert inked_rows.max() > CAPTION_SIZE + 5, "the caption's second line is inside the picture"
    assert [d for _, d in pictures[:-1]] == [GIF_STEP_MS] * len(summary["steps"])
    assert pictures[-1][1] > GIF_STEP_MS  # the outcome stays a little longer


def test_a_pair_without_frames_still_gets_its_page_and_no_gif(tmp_path: Path) -> None:
    summary = {"success": True, "steps": [{"skill": "push", "result": "success"}]}
    html, gif = write_replay(PairRecording(tmp_path), summary)
    assert gif is None and not (tmp_path / "replay.gif").exists()
    assert len(replay_data(html.read_text())["steps"]) == 1


def test_in_a_browser_the_player_steps_plays_and_shows_the_tree(
        recording: tuple[PairRecording, dict[str, Any]], browser: Browser) -> None:
    rec, summary = recording
    html, _ = write_replay(rec, summary)
    count = len(summary["steps"])
    errors: list[str] = []
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    try:
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(html.as_uri())
        assert page.text_content("#position") == f"step 1 of {count}"
        assert "topple_top: success" in (page.text_content("#line") or "")
        assert page.evaluate("document.getElementById('before').naturalWidth") == 480
        assert page.is_visible("#section") and page.locator("#tree svg g.node").count() == 3
        page.click("#next")
        assert page.text_content("#position") == f"step 2 of {count}"
        assert "the arm stopped" in (page.text_content("#line") or "")
        assert page.is_hidden("#section-view")
        page.click("#steps li >> nth=2")
        assert "hold by the operator" in (page.text_content("#line") or "")
        assert page.evaluate("getComputedStyle(document.getElementById('after')).visibility") == "hidden"
        page.keyboard.press("ArrowLeft")
        assert page.text_content("#position") == f"step 2 of {count}"
        page.click("#play")
        page.wait_for_function(f"document.getElementById('position').textContent === 'step {count} of {count}'",
                               timeout=30_000)  # a hang guard: play walks to the end and stops
        page.wait_for_function("document.getElementById('play').textContent.includes('play')", timeout=30_000)
        assert page.input_value("#slider") == str(count - 1)
    finally:
        page.close()
    assert errors == []


def recorded_run(tmp_path: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[Path, dict[str, Any]]:
    """Run one recorded pair; returns its folder and summary, after checking the run says where the replay is."""
    assert main(["run", "--seed", "2", "--record", str(tmp_path), "--no-log", "--in-process", *extra]) == 0
    pair = tmp_path / "pair-000"
    assert f"replay: open {pair / 'replay.html'} in a browser" in capsys.readouterr().out
    return pair, json.loads((pair / "summary.json").read_text())


@pytest.mark.slow
def test_a_recorded_pair_has_a_replay_with_one_position_per_step(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pair, summary = recorded_run(tmp_path, capsys, "--perception", "oracle")
    trees = sorted(pair.glob("tree-*.svg"))
    assert len(trees) == len(sorted(pair.glob("tree-*.txt"))) == len(summary["steps"]) > 0
    for svg in trees:
        statuses = {g.get("data-status") for g in ET.parse(svg).iter(f"{SVG}g") if g.get("class") == "node"}
        assert "SUCCESS" in statuses
    data = replay_data((pair / "replay.html").read_text())
    assert [s["line"].split(":")[0] for s in data["steps"]] == [s["skill"] for s in summary["steps"]]
    assert len(data["images"]) == len(list(pair.glob("perceive-*.png")))
    assert all(s["before"] is not None and s["tree"] is not None for s in data["steps"])
    assert gif_frames(pair / "replay.gif") == len(summary["steps"]) + 1 > 1


@pytest.mark.slow
def test_the_camera_pipeline_records_a_replay_too(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """With KeypointNet (the default) the frames are the ones perceived."""
    assert shipped_weights() is not None
    pair, summary = recorded_run(tmp_path, capsys, "--combo", "side+side-io")
    data = replay_data((pair / "replay.html").read_text())
    assert len(data["steps"]) == len(summary["steps"]) > 0
    assert decoded(data["images"][data["steps"][0]["before"]]).size == (640, 480)
    assert gif_frames(pair / "replay.gif") > 1
