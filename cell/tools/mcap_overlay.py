"""The keypoint overlay of a recorded perception as Foxglove image annotations (``/perception/annotations``).

The same picture as :func:`cell.tools.record.draw_perception` draws into a PNG, kept as vectors so
Foxglove draws it over ``/camera/image`` (same colours: toe red, heel blue, topline yellow, outside
magenta, inside cyan; filled = visible, ring = hidden; box keypoints green; problems red).
"""

from __future__ import annotations

import numpy as np
from foxglove.messages import (
    CircleAnnotation,
    Color,
    ImageAnnotations,
    Point2,
    PointsAnnotation,
    PointsAnnotationType,
    TextAnnotation,
    Timestamp,
)
from numpy.typing import NDArray

from cell.tools.record import BOX_COLOUR, KEYPOINT_COLOURS, project
from domain.perceived import PerceivedShoe, Perception
from hal.messages import RgbdFrame


def _colour(rgb: tuple[int, int, int], alpha: float = 1.0) -> Color:
    return Color(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=alpha)


def image_annotations(frame: RgbdFrame, perception: Perception, world_T_camera: NDArray[np.float64],
                stamp: Timestamp) -> ImageAnnotations:
    """The keypoint overlay of cell.tools.record.draw_perception as Foxglove image annotations."""
    circles: list[CircleAnnotation] = []
    texts: list[TextAnnotation] = []
    points: list[PointsAnnotation] = []
    white = Color(r=1.0, g=1.0, b=1.0, a=1.0)
    shadow = Color(r=0.0, g=0.0, b=0.0, a=0.5)
    shoes: list[tuple[str, PerceivedShoe]] = [("table", s) for s in perception.shoes] + \
        [("box", s) for s in perception.shoes_in_box]
    for where, shoe in shoes:
        px = project(shoe.keypoints, frame.intrinsics, world_T_camera)
        for (u, v), seen, rgb in zip(px, shoe.visible, KEYPOINT_COLOURS, strict=False):
            if not (np.isfinite(u) and np.isfinite(v)):
                continue
            circles.append(CircleAnnotation(timestamp=stamp, position=Point2(x=float(u), y=float(v)), diameter=10.0,
                                            thickness=2.0, outline_color=_colour(rgb),
                                            fill_color=_colour(rgb, 1.0 if seen else 0.0)))
        x0, y0, x1, y1 = (float(c) for c in shoe.pixel_bbox)
        if x1 > x0 and y1 > y0:
            points.append(PointsAnnotation(timestamp=stamp, type=PointsAnnotationType.LineLoop, thickness=1.0,
                                           points=[Point2(x=x0, y=y0), Point2(x=x1, y=y0), Point2(x=x1, y=y1),
                                                   Point2(x=x0, y=y1)], outline_color=white))
        head = px[:2].mean(axis=0)
        if np.all(np.isfinite(head)):
            label = str(shoe.state) + (f"/{shoe.visible_side}" if shoe.visible_side is not None else "")
            texts.append(TextAnnotation(timestamp=stamp, position=Point2(x=float(head[0]) + 8, y=float(head[1])),
                                        text=label + (" (in box)" if where == "box" else ""), font_size=14.0,
                                        text_color=white, background_color=shadow))
    if perception.box is not None:
        box = perception.box
        for name, point in (("P_A", box.p_a), ("P_B", box.p_b), ("P_C", box.p_c)):
            (u, v), = project(np.array([point]), frame.intrinsics, world_T_camera)
            circles.append(CircleAnnotation(timestamp=stamp, position=Point2(x=float(u), y=float(v)), diameter=8.0,
                                            thickness=2.0, outline_color=_colour(BOX_COLOUR),
                                            fill_color=_colour(BOX_COLOUR)))
            texts.append(TextAnnotation(timestamp=stamp, position=Point2(x=float(u) + 6, y=float(v) - 6), text=name,
                                        font_size=12.0, text_color=_colour(BOX_COLOUR), background_color=shadow))
    for i, problem in enumerate(perception.problems[:4]):
        texts.append(TextAnnotation(timestamp=stamp, position=Point2(x=6.0, y=18.0 + 16 * i), text=problem[:90],
                                    font_size=12.0, text_color=Color(r=1.0, g=0.3, b=0.3, a=1.0),
                                    background_color=shadow))
    return ImageAnnotations(timestamp=stamp, circles=circles, points=points, texts=texts)
