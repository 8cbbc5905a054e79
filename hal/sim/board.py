"""A ChArUco board carried by the simulated arm, drawn into the simulated D415's colour and depth.

Why: hand-eye calibration (``cell calibrate camera``) must be tested end to end in simulation, so
the simulated camera has to see the board the arm carries, with the projection the renderer uses
for everything else. :class:`FlangeBoard` is a :class:`hal.sim.world.FlangeAttachment`: set it as
``CellWorld.flange_attachment`` and every render draws the board at the arm's pose.

How: the board is a planar plate (the printed board plus a white margin). Its texture is OpenCV's
own ``CharucoBoard.generateImage``, so the markers are exactly those the detector looks for. The
texture is mapped into the image by the homography of the plate's four corners (exact for a plane
under the pinhole model), warped at 4x the image resolution and averaged down, so edges are
anti-aliased like a camera's; depth is the exact ray-plane intersection, composited through the
renderer's z-buffer. The renderer lights and adds noise to it afterwards like to the rest.

Board frame (OpenCV's): origin at the chessboard's outer corner next to marker 0, x along the
columns, y along the rows, z into the board; the printed face looks along -z.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from hal.sim.render import Renderer

PIXELS_PER_SQUARE = 48
"""Texture resolution: well above what the camera resolves of a square (20-40 px), so it never limits."""
SUPERSAMPLE = 4
"""Image-space supersampling of the warp (anti-aliasing of marker edges)."""
BLACK, WHITE = 25.0, 230.0
"""Printed black and white before lighting (a matte print on a white plate, not pure 0/255)."""
BACK_GREY = 110.0
"""Colour of the plate's back, drawn when the printed face looks away from the camera."""


@dataclass(frozen=True)
class FlangeBoard:
    """A ChArUco board rigidly on the TCP: ``tcp_T_board`` (4x4) places the board frame in the TCP frame.

    ``margin_m`` is the white border of the plate around the chessboard area.
    """

    board: cv2.aruco.CharucoBoard
    tcp_T_board: NDArray[np.float64]
    margin_m: float = 0.01

    @property
    def square_m(self) -> float:
        return float(self.board.getSquareLength())

    @cached_property
    def _margin_px(self) -> int:
        return int(round(self.margin_m / self.square_m * PIXELS_PER_SQUARE))

    @property
    def size_m(self) -> tuple[float, float]:
        """The chessboard area (x along the columns, y along the rows), metres."""
        cols, rows = self.board.getChessboardSize()
        return cols * self.square_m, rows * self.square_m

    @cached_property
    def texture(self) -> NDArray[np.float32]:
        """The plate's printed face, grey levels BLACK..WHITE (rows = board y, columns = board x)."""
        cols, rows = self.board.getChessboardSize()
        m = self._margin_px
        img = self.board.generateImage((cols * PIXELS_PER_SQUARE + 2 * m, rows * PIXELS_PER_SQUARE + 2 * m),
                                       marginSize=m, borderBits=1)
        face: NDArray[np.float32] = BLACK + (WHITE - BLACK) * (img.astype(np.float32) / 255.0)
        return face

    def plate_corners(self) -> NDArray[np.float64]:
        """The plate's four corners in the board frame (4 x 3), in texture order (top-left, clockwise)."""
        w, h = self.size_m
        m = self._margin_px * self.square_m / PIXELS_PER_SQUARE
        return np.array([[-m, -m, 0.0], [w + m, -m, 0.0], [w + m, h + m, 0.0], [-m, h + m, 0.0]])

    def placed(self, world_T_tcp: NDArray[np.float64]) -> PlacedBoard:
        return PlacedBoard(self, np.asarray(world_T_tcp, dtype=float) @ self.tcp_T_board)


@dataclass(frozen=True)
class PlacedBoard:
    """The board at ``world_T_board``: a :class:`hal.sim.render.Overlay`."""

    board: FlangeBoard
    world_T_board: NDArray[np.float64]

    def draw(self, renderer: Renderer, color: NDArray[np.float32], zbuf: NDArray[np.float64]) -> None:
        k = renderer.intrinsics
        corners = self.board.plate_corners() @ self.world_T_board[:3, :3].T + self.world_T_board[:3, 3]
        pc = renderer.to_camera(corners)
        if np.any(pc[:, 2] <= 0.01):  # behind or at the camera: not drawn (as the renderer's facets)
            return
        px = np.stack([k.fx * pc[:, 0] / pc[:, 2] + k.cx, k.fy * pc[:, 1] / pc[:, 2] + k.cy], 1)
        x0, y0 = np.floor(px.min(0)).astype(int)
        x1, y1 = np.ceil(px.max(0)).astype(int) + 1
        x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1), k.width), min(int(y1), k.height)
        if x1 <= x0 or y1 <= y0:
            return
        normal_c = self.world_T_board[:3, 2] @ renderer.world_T_camera[:3, :3]  # board z in the camera frame
        offset = float(normal_c @ pc[0])
        face_seen = offset > 0.0  # the camera is on the -z side of the board: the printed face is seen
        tex = self.board.texture if face_seen else np.full((2, 2), BACK_GREY, np.float32)
        th, tw = tex.shape
        src = np.array([[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]], np.float32)
        dst = ((px - [x0, y0] + 0.5) * SUPERSAMPLE - 0.5).astype(np.float32)
        homography = cv2.getPerspectiveTransform(src, dst)
        big = ((x1 - x0) * SUPERSAMPLE, (y1 - y0) * SUPERSAMPLE)
        shade = cv2.warpPerspective(tex, homography, big, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        cover = cv2.warpPerspective(np.ones_like(tex), homography, big, flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT)
        shade = cv2.resize(shade, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        alpha = cv2.resize(cover, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        u, v = np.meshgrid(np.arange(x0, x1) + 0.0, np.arange(y0, y1) + 0.0)
        rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = offset / (rays @ normal_c)
        sub_z = zbuf[y0:y1, x0:x1]
        win = (alpha > 0.5) & (t > 0) & (t < sub_z - 1e-5)
        if not win.any():
            return
        lambert = 0.55 + 0.45 * abs(float(self.world_T_board[:3, 2] @ renderer.light))
        a = np.clip(alpha, 0.0, 1.0)[..., None]
        sub_c = color[y0:y1, x0:x1]
        mixed = (shade[..., None] * lambert) + (1.0 - a) * sub_c  # shade is already weighted by coverage
        sub_c[win] = mixed[win]
        sub_z[win] = t[win]
