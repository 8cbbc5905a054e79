"""Pictures of what the physics did: section episodes as a PNG strip of frames (or a GIF), shoes meeting
on the table in plan view."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Polygon as PolygonPatch
from numpy.typing import NDArray

from domain.catalogue import ShoeModel
from hal.sim.section import FINGER_LENGTH, NEST_SCALE, SectionPose, SectionResult, TraceFrame

SOLE_COLOUR, UPPER_COLOUR, FIRST_COLOUR = "#5b4636", "#d9a066", "#8fb3d9"


def _draw_shoe(ax: Axes, shoe: ShoeModel, pose: SectionPose, upper_colour: str, scale: float = 1.0) -> None:
    for polys, colour in ((shoe.upper, upper_colour), (shoe.sole, SOLE_COLOUR)):
        for poly in polys:
            pts = pose.transform(np.array(poly) * [1.0, scale]) * 1000
            ax.add_patch(PolygonPatch(pts, closed=True, fc=colour, ec="black", lw=0.6))
    com = pose.transform(np.array([shoe.com]))[0] * 1000
    ax.plot(com[0], com[1], "k+", ms=5)
    z = np.array(pose.z_axis) * 25
    o = np.array([pose.y, pose.z]) * 1000
    ax.annotate("", tuple(o + z), tuple(o), arrowprops={"arrowstyle": "->", "color": "crimson", "lw": 1.0})


def _draw_frame(ax: Axes, shoe: ShoeModel, frame: TraceFrame, result: SectionResult) -> None:
    ax.axhspan(-15, 0, color="#bbbbbb")
    if result.box is not None:
        w, h, t = (v * 1000 for v in (result.box.width, result.box.height, result.box.wall))
        for y0 in (-w / 2 - t, w / 2):
            ax.add_patch(PolygonPatch([(y0, 0), (y0 + t, 0), (y0 + t, h), (y0, h)], fc="#a07850", ec="black"))
    if frame.first is not None:
        _draw_shoe(ax, shoe, frame.first, FIRST_COLOUR, NEST_SCALE)
    _draw_shoe(ax, shoe, frame.shoe, UPPER_COLOUR)
    if frame.finger is not None:
        y, z, phi = frame.finger
        tip = np.array([y, z]) * 1000
        back = tip + np.array([-np.sin(phi), np.cos(phi)]) * FINGER_LENGTH * 1000
        ax.plot([tip[0], back[0]], [tip[1], back[1]], color="#2f7f4f", lw=6,
                solid_capstyle="round", alpha=0.8)
    ax.set_title(f"t={frame.t:.2f} s", fontsize=7)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=5)


def _limits(shoe: ShoeModel, result: SectionResult) -> tuple[tuple[float, float], tuple[float, float]]:
    ys, zs = [], []
    for f in result.trace:
        for pose in (f.shoe, f.first):
            if pose is not None:
                pts = pose.transform(np.array(shoe.outline)) * 1000
                ys += [pts[:, 0].min(), pts[:, 0].max()]
                zs += [pts[:, 1].max()]
        if f.finger is not None:
            ys.append(f.finger[0] * 1000)
            zs.append(f.finger[1] * 1000 + FINGER_LENGTH * 1000)
    if result.box is not None:
        half = result.box.width * 500 + result.box.wall * 1000
        ys += [-half - 10, half + 10]
    return (min(ys) - 15, max(ys) + 15), (-15, max(zs) + 15)


def save_strip(shoe: ShoeModel, result: SectionResult, out: str | Path, frames: int = 8, title: str = "") -> Path:
    """Write ``frames`` evenly spaced trace frames side by side (PNG), or an animation if ``out`` ends in .gif."""
    if not result.trace:
        raise ValueError("the result has no trace: run the episode with trace=True")
    out = Path(out)
    xlim, ylim = _limits(shoe, result)
    if out.suffix.lower() == ".gif":
        return _save_gif(shoe, result, out, xlim, ylim, title)
    picks = np.unique(np.linspace(0, len(result.trace) - 1, frames).round().astype(int))
    fig, axes = plt.subplots(1, len(picks), figsize=(2.0 * len(picks), 2.4), squeeze=False)
    for ax, i in zip(axes[0], picks, strict=True):
        _draw_frame(ax, shoe, result.trace[i], result)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
    fig.suptitle(title or f"{shoe.name}: {result.label}, {result.placement}", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _save_gif(shoe: ShoeModel, result: SectionResult, out: Path, xlim: tuple[float, float],
              ylim: tuple[float, float], title: str) -> Path:
    from PIL import Image

    images = []
    for frame in result.trace:
        fig, ax = plt.subplots(figsize=(3.2, 2.6))
        _draw_frame(ax, shoe, frame, result)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        fig.suptitle(title or shoe.name, fontsize=8)
        fig.canvas.draw()
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()))  # type: ignore[attr-defined]
        plt.close(fig)
    out.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / 30), loop=0)
    return out


def save_plan(before: tuple[NDArray[np.float64], ...], after: tuple[NDArray[np.float64], ...], names: tuple[str, ...],
              walls: tuple[tuple[tuple[float, float], tuple[float, float]], ...], out: str | Path,
              title: str = "") -> Path:
    """Plan view (mm, table frame) of shoe footprints before (dashed outlines) and after (filled), and the box walls."""
    out = Path(out)
    fig, ax = plt.subplots(figsize=(5.0, 4.2))
    colours = (UPPER_COLOUR, FIRST_COLOUR)
    for (a, b) in walls:
        ax.plot([a[0] * 1000, b[0] * 1000], [a[1] * 1000, b[1] * 1000], color="#555555", lw=2.0)
    for i, (start, end, name) in enumerate(zip(before, after, names, strict=True)):
        colour = colours[i % len(colours)]
        ax.add_patch(PolygonPatch(start * 1000, closed=True, fill=False, ec=colour, ls="--", lw=1.2))
        ax.add_patch(PolygonPatch(end * 1000, closed=True, fc=colour, ec="black", lw=0.8, alpha=0.85))
        c0, c1 = start.mean(axis=0) * 1000, end.mean(axis=0) * 1000
        if float(np.linalg.norm(c1 - c0)) > 2.0:
            ax.annotate("", tuple(c1), tuple(c0), arrowprops={"arrowstyle": "->", "color": "crimson", "lw": 1.2})
        ax.text(c1[0], c1[1], name, ha="center", va="center", fontsize=8)
    points = np.vstack([*before, *after]) * 1000
    lo, hi = points.min(axis=0) - 40, points.max(axis=0) + 40
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
