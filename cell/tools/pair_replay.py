"""A pair's replay, built from what `cell run --record` kept: ``replay.html`` (a player) and ``replay.gif``.

The page holds everything it shows (camera frames as JPEG data URIs, the tree snapshots as inline
SVG, section pictures as PNG) and needs no network: one file to mail or attach to a ticket. Each
step of the pair's summary is one position of the player: the camera before the step (the
perception it was planned on) and after it, the tree's statuses when the step ended (scrolled to
the branch it ran), the section physics when the simulator kept them, and the step's line. The GIF
is the camera frames with each step's caption, about a second each, for a chat.

A summary step is matched to the tree snapshot taken when it ended by its ``skill: result`` label;
the entries the runtime adds itself (``hold``, ``resume``) have no snapshot and show the last one.
"""

from __future__ import annotations

import base64
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from html import escape
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from trees.layout import font

GIF_STEP_MS, GIF_END_MS = 1000, 2500
JPEG_QUALITY = 90
CAPTION_SIZE, CAPTION_PAD = 15, 8
RGB = tuple[int, int, int]


@dataclass(frozen=True)
class TreeSnapshot:
    """The tree after one skill ended: the label ``skill: result``, its SVG, the section picture if any,
    and how many camera frames had been recorded by then."""

    label: str
    svg: Path
    frames_before: int
    section: Path | None = None


@dataclass
class PairRecording:
    """What the recorder wrote for one pair, in the order it happened (frames, one snapshot per skill)."""

    folder: Path
    frames: list[Path] = field(default_factory=list)
    snapshots: list[TreeSnapshot] = field(default_factory=list)


@dataclass(frozen=True)
class ReplayStep:
    """One position of the player: a step of the summary and the pictures that show it."""

    number: int
    skill: str
    result: str
    tone: str
    line: str
    before: Path | None
    after: Path | None
    tree: Path | None
    section: Path | None


def step_line(step: dict[str, Any]) -> str:
    """``place_first: success, goal achieved, shoe side-inside (message)``: what a person reads of a step."""
    parts = [f"{step['skill']}: {step['result']}"]
    if step.get("goal"):
        parts.append(f"goal {step['goal']}")
    if step.get("shoe_state"):
        parts.append(f"shoe {step['shoe_state']}")
    line = ", ".join(parts)
    message = str(step.get("message") or "")
    return f"{line} ({message})" if message and message != step["skill"] else line


def replay_steps(summary: dict[str, Any], recording: PairRecording) -> list[ReplayStep]:
    """One :class:`ReplayStep` per entry of ``summary["steps"]``, with the frames and snapshot of each."""
    frames, snapshots = recording.frames, recording.snapshots
    steps: list[ReplayStep] = []
    taken = 0
    before = frames[0] if frames else None
    tree: Path | None = None
    for number, step in enumerate(summary.get("steps", []), start=1):
        label = f"{step['skill']}: {step['result']}"
        section = after = None
        if taken < len(snapshots) and snapshots[taken].label == label:
            snap = snapshots[taken]
            taken += 1
            tree, section = snap.svg, snap.section
            if snap.frames_before:
                before = frames[snap.frames_before - 1]
            after = frames[snap.frames_before] if snap.frames_before < len(frames) else None
        steps.append(ReplayStep(number, str(step["skill"]), str(step["result"]), step_tone(step), step_line(step),
                                before, after, tree, section))
        before = after or before
    return steps


def step_tone(step: dict[str, Any]) -> str:
    """The step's colour: ``ok`` (executed), ``warn`` (executed, but the next perception found its goal
    missed), ``bad`` (a failure or a cancel) or ``note`` (the runtime's hold and resume)."""
    result = str(step["result"])
    if result == "success":
        return "warn" if step.get("goal") == "missed" else "ok"
    return "bad" if "failure" in result or result == "canceled" else "note"


def outcome_line(summary: dict[str, Any]) -> str:
    """``packed: 3 steps, robot 15.1 s, 1 topples, 0 retries`` (or why the pair was not packed)."""
    head = "packed" if summary.get("success") else f"not packed: {summary.get('failure') or 'no reason given'}"
    return (f"{head}; {len(summary.get('steps', []))} steps, robot {float(summary.get('robot_time_s', 0)):.1f} s, "
            f"{summary.get('toppling_count', 0)} topples, {summary.get('retries', 0)} retries")


def write_replay(recording: PairRecording, summary: dict[str, Any],
                 marker_colours: Sequence[RGB] = ()) -> tuple[Path, Path | None]:
    """Write ``replay.html`` and (when a camera frame was recorded) ``replay.gif`` into the pair's folder.

    ``marker_colours``: the colours drawn on the frames (keypoints), kept exact in the GIF's palette.
    """
    steps = replay_steps(summary, recording)
    html = recording.folder / "replay.html"
    html.write_text(replay_html(recording.folder.name, summary, steps), encoding="utf-8")
    gif = recording.folder / "replay.gif"
    return html, write_gif(gif, summary, steps, recording.frames, marker_colours)


# ------------------------------------------------------------------------------ the page


class _Images:
    """Data URIs, each stored once and referred to by index (a frame is one step's after and the next's before)."""

    def __init__(self) -> None:
        self.uris: list[str] = []
        self._index: dict[Path, int] = {}

    def add(self, path: Path | None, as_jpeg: bool) -> int | None:
        if path is None:
            return None
        if path not in self._index:
            self._index[path] = len(self.uris)
            self.uris.append(_data_uri(path, as_jpeg))
        return self._index[path]


def _data_uri(path: Path, as_jpeg: bool) -> str:
    if not as_jpeg:
        return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")
    out = io.BytesIO()
    with Image.open(path) as image:
        image.convert("RGB").save(out, format="JPEG", quality=JPEG_QUALITY)
    return "data:image/jpeg;base64," + base64.b64encode(out.getvalue()).decode("ascii")


def replay_data(summary: dict[str, Any], steps: Sequence[ReplayStep]) -> dict[str, Any]:
    """What the page's script plays: the images once each, the tree SVGs once each, and per step indices."""
    images = _Images()
    trees: list[str] = []
    tree_index: dict[Path, int] = {}
    out_steps = []
    for step in steps:
        if step.tree is not None and step.tree not in tree_index:
            tree_index[step.tree] = len(trees)
            trees.append(step.tree.read_text(encoding="utf-8"))
        out_steps.append({"line": step.line, "tone": step.tone,
                          "before": images.add(step.before, as_jpeg=True),
                          "after": images.add(step.after, as_jpeg=True),
                          "tree": None if step.tree is None else tree_index[step.tree],
                          "section": images.add(step.section, as_jpeg=False)})
    return {"outcome": outcome_line(summary), "success": bool(summary.get("success")), "images": images.uris,
            "trees": trees, "steps": out_steps}


def replay_html(name: str, summary: dict[str, Any], steps: Sequence[ReplayStep]) -> str:
    """The player page of one pair (``name`` is its folder, e.g. ``pair-000``)."""
    title = f"{name}: {summary.get('shoe', '?')}, {summary.get('combo', '?')}, seed {summary.get('seed', '?')}"
    data = json.dumps(replay_data(summary, steps)).replace("</", "<\\/")  # no "</script>" inside the data
    items = "\n".join(f'<li class="step {s.tone}" data-step="{i}">{escape(s.line)}</li>'
                      for i, s in enumerate(steps))
    outcome_class = "ok" if summary.get("success") else "bad"
    return _PAGE.format(title=escape(title), outcome=escape(outcome_line(summary)), outcome_class=outcome_class,
                        last=max(len(steps) - 1, 0), count=len(steps), items=items, style=_STYLE, data=data,
                        script=_SCRIPT)


_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>Replay {title}</title>
<style>{style}</style>
</head>
<body>
<header>
<h1>Replay {title}</h1>
<p class="outcome {outcome_class}">{outcome}</p>
</header>
<nav class="controls">
<button id="prev" type="button" title="previous step (left arrow)">&#9664; previous</button>
<button id="play" type="button" title="play or pause (space)">&#9654; play</button>
<button id="next" type="button" title="next step (right arrow)">next &#9654;</button>
<input id="slider" type="range" min="0" max="{last}" value="0" step="1" aria-label="step">
<span id="position">step 1 of {count}</span>
</nav>
<p id="line" class="line"></p>
<main>
<section class="camera">
<figure><img id="before" alt="camera before the step"><figcaption>camera before the step (what it was planned on)</figcaption></figure>
<figure><img id="after" alt="camera after the step"><figcaption id="after-caption">camera after the step</figcaption></figure>
</section>
<section class="tree">
<figure><div id="tree" class="tree-view"></div><figcaption>the tree when the step ended (thick outline: the branch it ran)</figcaption></figure>
</section>
</main>
<section id="section-view" class="section" hidden>
<figure><img id="section" alt="section physics of the step"><figcaption>section physics of the step</figcaption></figure>
</section>
<h2>Steps</h2>
<ol id="steps" class="steps">
{items}
</ol>
<script id="replay-data" type="application/json">{data}</script>
<script>{script}</script>
</body>
</html>
"""

_STYLE = """
body { font-family: 'Liberation Sans', Arial, Helvetica, sans-serif; margin: 16px; color: #222; background: #fff; }
h1 { font-size: 20px; margin: 0 0 4px 0; } h2 { font-size: 16px; margin: 16px 0 4px 0; }
.outcome { margin: 0 0 10px 0; font-weight: bold; } .outcome.ok { color: #2e7d32; } .outcome.bad { color: #c62828; }
.controls { display: flex; gap: 8px; align-items: center; position: sticky; top: 0; background: #fff;
  padding: 6px 0; z-index: 1; }
.controls button { font-size: 14px; padding: 4px 10px; min-width: 96px; }
#slider { flex: 1; max-width: 480px; } #position { min-width: 110px; }
.line { font-size: 16px; margin: 6px 0 10px 0; padding: 6px 10px; border-left: 6px solid #8a8a8a; background: #f4f4f4; }
.line.ok { border-color: #2e7d32; } .line.warn { border-color: #e6a100; } .line.bad { border-color: #c62828; }
main { display: flex; gap: 16px; align-items: flex-start; }
figure { margin: 0 0 8px 0; } figcaption { font-size: 12px; color: #555; }
.camera img { display: block; width: 400px; height: 300px; object-fit: contain; background: #ddd; }
.tree-view { max-height: calc(100vh - 150px); max-width: calc(100vw - 470px); overflow: auto; border: 1px solid #ccc; }
.tree-view svg { display: block; }
.section img { max-width: 100%; }
.steps li { cursor: pointer; padding: 2px 4px; } .steps li.current { background: #ffe8a3; font-weight: bold; }
.steps li.bad { color: #c62828; } .steps li.warn { color: #9a6700; } .steps li.note { color: #555; font-style: italic; }
"""

_SCRIPT = """
(function () {
  const data = JSON.parse(document.getElementById('replay-data').textContent);
  const steps = data.steps, $ = (id) => document.getElementById(id);
  const slider = $('slider'), items = document.querySelectorAll('#steps li');
  let current = 0, timer = null;
  function image(el, index) {
    if (index === null) { el.removeAttribute('src'); el.style.visibility = 'hidden'; }
    else { el.src = data.images[index]; el.style.visibility = 'visible'; }
  }
  function show(i) {
    current = Math.max(0, Math.min(steps.length - 1, i));
    const step = steps[current];
    if (!step) { $('line').textContent = 'this pair ran no step'; return; }
    slider.value = current;
    $('position').textContent = 'step ' + (current + 1) + ' of ' + steps.length;
    $('line').textContent = (current + 1) + '. ' + step.line;
    $('line').className = 'line ' + step.tone;
    image($('before'), step.before);
    image($('after'), step.after);
    $('after-caption').textContent = step.after === null ? 'no camera frame after this step'
                                                         : 'camera after the step';
    const view = $('tree');
    view.innerHTML = step.tree === null ? '<p>no tree snapshot for this step</p>' : data.trees[step.tree];
    const branch = view.querySelectorAll('g.node[data-on-branch]');
    if (branch.length) {
      const tip = branch[branch.length - 1].getBoundingClientRect(), box = view.getBoundingClientRect();
      view.scrollTop += tip.top - box.top - view.clientHeight / 3;
    }
    $('section-view').hidden = step.section === null;
    if (step.section !== null) { $('section').src = data.images[step.section]; }
    items.forEach((li, k) => li.classList.toggle('current', k === current));
  }
  function pause() { clearInterval(timer); timer = null; $('play').innerHTML = '&#9654; play'; }
  function play() {
    if (current >= steps.length - 1) { show(0); }
    $('play').innerHTML = '&#10073;&#10073; pause';
    timer = setInterval(() => { if (current >= steps.length - 1) { pause(); } else { show(current + 1); } }, 1500);
  }
  $('play').addEventListener('click', () => (timer === null ? play() : pause()));
  $('prev').addEventListener('click', () => { pause(); show(current - 1); });
  $('next').addEventListener('click', () => { pause(); show(current + 1); });
  slider.addEventListener('input', () => { pause(); show(Number(slider.value)); });
  items.forEach((li, k) => li.addEventListener('click', () => { pause(); show(k); }));
  document.addEventListener('keydown', (e) => {
    if (e.key === 'ArrowLeft') { pause(); show(current - 1); }
    else if (e.key === 'ArrowRight') { pause(); show(current + 1); }
    else if (e.key === ' ') { e.preventDefault(); timer === null ? play() : pause(); }
  });
  show(0);
})();
"""


# ------------------------------------------------------------------------------ the GIF


def write_gif(path: Path, summary: dict[str, Any], steps: Sequence[ReplayStep], frames: Sequence[Path],
              marker_colours: Sequence[RGB] = ()) -> Path | None:
    """Each step's camera frame before it with the step's line under it, then the last frame with the
    outcome; None (nothing written) when no frame was recorded. Every picture has the same size (a
    GIF's frames are cut to its first): the largest frame over the longest caption."""
    if not frames:
        return None
    shots = [(s.before, f"step {s.number}/{len(steps)}: {s.line}") for s in steps if s.before is not None]
    shots.append((frames[-1], "end: " + outcome_line(summary)))
    images = []
    for frame, _ in shots:
        with Image.open(frame) as opened:
            images.append(opened.convert("RGB"))
    width, height = max(i.width for i in images), max(i.height for i in images)
    face = font(CAPTION_SIZE)
    captions = [_wrap(caption, width - 2 * CAPTION_PAD, face) for _, caption in shots]
    line_h = CAPTION_SIZE + 5
    size = (width, height + 2 * CAPTION_PAD + line_h * max(len(c) for c in captions))
    pictures = []
    for image, lines in zip(images, captions, strict=True):
        picture = Image.new("RGB", size, "#ffffff")
        picture.paste(image, (0, 0))
        draw = ImageDraw.Draw(picture)
        for i, line in enumerate(lines):
            draw.text((CAPTION_PAD, height + CAPTION_PAD + i * line_h), line, font=face, fill="#222222")
        pictures.append(_paletted(picture, marker_colours))
    durations = [GIF_STEP_MS] * (len(pictures) - 1) + [GIF_END_MS]
    pictures[0].save(path, format="GIF", save_all=True, append_images=pictures[1:], duration=durations, loop=0)
    return path


def _paletted(image: Image.Image, keep: Sequence[RGB]) -> Image.Image:
    """The frame in 256 colours: the pixels of ``keep``'s colours exactly (a GIF's adaptive palette
    loses a few small keypoints' colours otherwise), the rest chosen for the frame, not dithered."""
    keep = [*keep, (255, 255, 255), (34, 34, 34)]  # and the caption's
    base = 256 - len(keep)
    adaptive = image.quantize(colors=base, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    palette = (adaptive.getpalette() or [])[: 3 * base]
    palette += [0] * (3 * base - len(palette))
    indexed = np.array(adaptive, dtype=np.uint8)
    rgb = np.asarray(image)
    for k, colour in enumerate(keep):
        indexed[(rgb == colour).all(axis=2)] = base + k
    out = Image.frombytes("P", image.size, indexed.tobytes())
    out.putpalette(palette + [c for colour in keep for c in colour])
    return out


def _wrap(text: str, width: float, face: ImageFont.FreeTypeFont) -> list[str]:
    """``text`` broken at spaces into lines no wider than ``width`` (at most three; the rest cut with ...)."""
    lines: list[str] = []
    for word in text.split():
        if lines and face.getlength(f"{lines[-1]} {word}") <= width:
            lines[-1] += f" {word}"
        else:
            lines.append(word)
    if len(lines) > 3:
        lines = lines[:3]
        lines[-1] += " ..."
    return lines or [""]
