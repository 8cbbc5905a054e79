"""Pixels + depth -> base frame and back, for the default and a tilted camera."""

import numpy as np

from domain.scene import default_camera_pose, rotation_x
from hal.messages import D415_COLOR_640x480
from perception.deproject import HeightMapper, deproject, intersect_plane_z, project


def _tilted() -> np.ndarray:
    t = default_camera_pose()
    t[:3, :3] = t[:3, :3] @ rotation_x(np.radians(12))
    return t


def test_round_trip_for_both_cameras() -> None:
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(0.3, 0.8, 50), rng.uniform(-0.3, 0.2, 50), rng.uniform(0.0, 0.15, 50)])
    for cam in (default_camera_pose(), _tilted()):
        px, depth = project(points, D415_COLOR_640x480, cam)
        assert np.all(depth > 0)
        back = deproject(px, depth, D415_COLOR_640x480, cam)
        assert np.allclose(back, points, atol=1e-9)
        on_plane = intersect_plane_z(px, points[:, 2], D415_COLOR_640x480, cam)
        assert np.allclose(on_plane, points, atol=1e-9)


def test_default_camera_axes() -> None:
    # image x to the right = world +y, image y down = world +x (domain.scene.default_camera_pose)
    cam = default_camera_pose()
    k = D415_COLOR_640x480
    centre = deproject(np.array([[k.cx, k.cy]]), np.array([1.0]), k, cam)[0]
    right = deproject(np.array([[k.cx + 100, k.cy]]), np.array([1.0]), k, cam)[0]
    down = deproject(np.array([[k.cx, k.cy + 100]]), np.array([1.0]), k, cam)[0]
    assert np.allclose(centre, [0.50, -0.05, 0.0], atol=1e-9)
    assert right[1] > centre[1] and np.isclose(right[0], centre[0])
    assert down[0] > centre[0] and np.isclose(down[1], centre[1])


def test_height_map_of_a_flat_table_and_holes() -> None:
    cam = _tilted()
    k = D415_COLOR_640x480
    u, v = np.meshgrid(np.arange(k.width, dtype=float), np.arange(k.height, dtype=float))
    px = np.column_stack([u.ravel(), v.ravel()])
    table = intersect_plane_z(px, 0.02, k, cam)
    _, depth = project(table, k, cam)
    depth_mm = np.round(depth * 1000).reshape(k.height, k.width).astype(np.uint16)
    depth_mm[10, 10] = 0
    h = HeightMapper(k, cam, table_z=0.02).heights(depth_mm)
    assert np.isnan(h[10, 10])
    assert np.nanmax(np.abs(h)) < 0.002
