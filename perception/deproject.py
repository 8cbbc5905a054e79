"""Pixels + depth -> robot base frame, through the intrinsics and the camera extrinsics.

``world_T_camera`` is the camera's optical frame in the base frame (a station config value; the sim
default is :func:`domain.scene.default_camera_pose`). Depth is the optical-frame z (what a D415
reports), so a pixel (u, v) with depth d is ``d * ((u - cx) / fx, (v - cy) / fy, 1)`` in the camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hal.messages import CameraIntrinsics


def pixel_rays(intrinsics: CameraIntrinsics, pixels: NDArray[np.float64]) -> NDArray[np.float64]:
    """Camera-frame rays with unit z (N x 3) through pixel coordinates (N x 2)."""
    px = np.asarray(pixels, float).reshape(-1, 2)
    k = intrinsics
    return np.column_stack([(px[:, 0] - k.cx) / k.fx, (px[:, 1] - k.cy) / k.fy, np.ones(len(px))])


def deproject(pixels: NDArray[np.float64], depth_m: NDArray[np.float64], intrinsics: CameraIntrinsics,
              world_T_camera: NDArray[np.float64]) -> NDArray[np.float64]:
    """Base-frame points (N x 3) of pixels (N x 2) at optical depths (N, metres)."""
    pc = pixel_rays(intrinsics, pixels) * np.asarray(depth_m, float).reshape(-1, 1)
    points: NDArray[np.float64] = pc @ world_T_camera[:3, :3].T + world_T_camera[:3, 3]
    return points


def project(points: NDArray[np.float64], intrinsics: CameraIntrinsics,
            world_T_camera: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pixels (N x 2) and optical depths (N) of base-frame points (N x 3)."""
    pc = (np.asarray(points, float).reshape(-1, 3) - world_T_camera[:3, 3]) @ world_T_camera[:3, :3]
    z = pc[:, 2]
    k = intrinsics
    with np.errstate(divide="ignore", invalid="ignore"):
        px = np.column_stack([k.fx * pc[:, 0] / z + k.cx, k.fy * pc[:, 1] / z + k.cy])
    return px, z


def intersect_plane_z(pixels: NDArray[np.float64], z: float | NDArray[np.float64], intrinsics: CameraIntrinsics,
                      world_T_camera: NDArray[np.float64]) -> NDArray[np.float64]:
    """Base-frame points where the pixels' rays meet the horizontal plane(s) at height ``z``."""
    rays_w = pixel_rays(intrinsics, pixels) @ world_T_camera[:3, :3].T
    origin = world_T_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (np.asarray(z, float) - origin[2]) / rays_w[:, 2]
    points: NDArray[np.float64] = origin + rays_w * t.reshape(-1, 1)
    return points


def pixels_per_metre(intrinsics: CameraIntrinsics, world_T_camera: NDArray[np.float64], table_z: float,
                     height: float) -> float:
    """Image pixels per metre on a horizontal plane ``height`` above the table (pinhole camera looking
    down; the camera's height above it at least 5 cm)."""
    dist = float(world_T_camera[2, 3]) - table_z - height
    return math.sqrt(intrinsics.fx * intrinsics.fy) / max(dist, 0.05)


@dataclass
class HeightMapper:
    """Per-pixel height above the table (m) from a depth image, for one camera; rays are cached."""

    intrinsics: CameraIntrinsics
    world_T_camera: NDArray[np.float64]
    table_z: float = 0.0
    _rz: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width, dtype=float), np.arange(k.height, dtype=float))
        r = self.world_T_camera[:3, :3]
        # world z of a pixel's point = (R[2] . ray) * depth + t_z
        self._rz = r[2, 0] * (u - k.cx) / k.fx + r[2, 1] * (v - k.cy) / k.fy + r[2, 2]

    def heights(self, depth_mm: NDArray[np.generic]) -> NDArray[np.float64]:
        """Height above the table per pixel; NaN where depth is missing (0) or not finite."""
        d = np.asarray(depth_mm, dtype=np.float64) / 1000.0
        h: NDArray[np.float64] = self._rz * d + self.world_T_camera[2, 3] - self.table_z
        h[~np.isfinite(d) | (d <= 0)] = np.nan
        return h
