"""Hand-eye calibration (`cell calibrate camera`): pose choice, solve, station file, and end to end in simulation.

Tolerances: in simulation the corners are found to ~0.1 px (the renderer's projection is exact and
the noise is the renderer's colour noise), which puts the recovered camera pose within ~0.05 mm and
~0.01 deg of the simulated one (measured: 0.03 mm, 0.005 deg). The end-to-end checks allow 1 mm and
0.05 deg: 20-30x that, so another seed or renderer tweak does not flake, and still a tenth of what a
grasp tolerates (a few mm).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cell.cli import main
from cell.commands.calibrate import Rig, calibrate
from cell.config import load_station_config
from cell.tools import hand_eye as he
from domain.scene import default_camera_pose
from hal.messages import D415_COLOR_640x480 as K

REPO = Path(__file__).resolve().parents[2]


def _perturbed_camera() -> np.ndarray:
    """A camera pose off the default by ~2-3 cm and ~2 deg, the kind of error a tape-measured mount has."""
    pose = default_camera_pose()
    pose[:3, :3] = cv2.Rodrigues(np.array([0.02, -0.03, 0.015]))[0] @ pose[:3, :3]
    pose[:3, 3] += [0.02, -0.015, 0.03]
    return pose


def _pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    return he.rotation_angle_deg(a[:3, :3].T @ b[:3, :3]), 1000.0 * float(np.linalg.norm(a[:3, 3] - b[:3, 3]))


def _synthetic_views(world_T_camera: np.ndarray, spec: he.BoardSpec, noise_px: float, seed: int) -> list[he.View]:
    """Views made by projecting the board's corners at the chosen poses (no renderer, no detector)."""
    rng = np.random.default_rng(seed)
    obj = np.asarray(spec.board().getChessboardCorners(), dtype=float)
    views = []
    for tcp in he.choose_poses(spec, world_T_camera, K, 10, seed=seed):
        camera_T_board = np.linalg.inv(world_T_camera) @ tcp @ spec.mount
        rvec = cv2.Rodrigues(camera_T_board[:3, :3])[0]
        img = cv2.projectPoints(obj, rvec, camera_T_board[:3, 3], K.matrix(), np.zeros(5))[0].reshape(-1, 2)
        img = img + rng.normal(0.0, noise_px, img.shape)
        ok, r, t = cv2.solvePnP(obj, img, K.matrix(), np.zeros(5))
        assert ok
        est = np.eye(4)
        est[:3, :3], est[:3, 3] = cv2.Rodrigues(r)[0], t.ravel()
        views.append(he.View(tcp, obj, img, est, 0.0))
    return views


# ----------------------------------------------------------------------------------------- pure parts


def test_a_board_spec_that_cannot_be_printed_is_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="smaller than square_m"):
        he.BoardSpec(marker_m=0.04)
    with pytest.raises(ValueError, match="not an OpenCV ArUco dictionary"):
        he.BoardSpec(dictionary="DICT_NOPE")
    with pytest.raises(ValueError, match="needs 60 markers but DICT_4X4_50 has 50"):
        he.BoardSpec(squares=(10, 12), dictionary="DICT_4X4_50")


def test_a_board_file_with_an_unknown_key_names_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "board.toml"
    path.write_text("[board]\nsquares = [6, 8]\nsquare_m = 0.025\nmarker_m = 0.018\nsize = 3\n")
    with pytest.raises(he.CalibrationError, match=r"board\.toml: board\.size: unknown key"):
        he.load_board(path)
    path.write_text("[board]\nsquares = [6, 8]\nsquare_m = 0.025\nmarker_m = 0.018\nposition = [0.1, 0.0, 0.0]\n")
    spec = he.load_board(path)
    assert spec.squares == (6, 8) and spec.mount[0, 3] == pytest.approx(0.1)


def test_chosen_poses_show_the_board_face_to_the_camera_inside_the_image() -> None:
    spec, camera = he.BoardSpec(), default_camera_pose()
    poses = he.choose_poses(spec, camera, K, 12)
    normals = []
    for tcp in poses:
        board = tcp @ spec.mount
        centre = board[:3, :3] @ spec.centre + board[:3, 3]
        pc = np.linalg.inv(camera) @ np.append(centre, 1.0)
        u, v = K.fx * pc[0] / pc[2] + K.cx, K.fy * pc[1] / pc[2] + K.cy
        assert 0.2 * K.width < u < 0.8 * K.width and 0.2 * K.height < v < 0.8 * K.height
        to_camera = camera[:3, 3] - centre
        face = -board[:3, 2]
        assert float(face @ to_camera) / np.linalg.norm(to_camera) > np.cos(np.radians(30))  # faces the camera
        normals.append(face)
    spread = max(he.rotation_angle_deg(cv2.Rodrigues(np.cross(a, b))[0]) for a in normals for b in normals)
    assert spread > 20.0  # tilted in different directions, as the solve needs


def test_the_solve_recovers_camera_and_mount_from_noisy_corners() -> None:
    spec, truth = he.BoardSpec(), _perturbed_camera()
    result = he.solve(_synthetic_views(truth, spec, noise_px=0.2, seed=3), spec, K)
    rot, trans = _pose_error(result.world_T_camera, truth)
    assert rot < 0.05 and trans < 1.0
    assert _pose_error(result.tcp_T_board, spec.mount)[1] < 1.0
    assert result.problems() == []
    assert result.reprojection_rms_px == pytest.approx(0.2 * np.sqrt(2), rel=0.3)  # RMS of 2-D pixel errors


def test_too_few_views_are_refused_naming_the_count() -> None:
    spec = he.BoardSpec()
    views = _synthetic_views(default_camera_pose(), spec, 0.1, seed=0)[:3]
    with pytest.raises(he.CalibrationError, match="only 3 usable views"):
        he.solve(views, spec, K)


def test_a_large_residual_is_a_problem() -> None:
    result = he.HandEyeResult(np.eye(4), np.eye(4), 0.9, 2.0, 1.2, 3.0, 0.4, 8)
    assert any("rotation residual 0.900 deg" in p for p in result.problems())
    assert any("translation residual" in p for p in result.problems(max_translation_mm=1.0))


def test_writing_the_camera_pose_keeps_every_other_line(tmp_path: Path) -> None:
    path = tmp_path / "station.toml"
    original = (REPO / "config" / "station" / "sim-remote.toml").read_text()
    path.write_text(original)
    pose = _perturbed_camera()
    he.write_camera_pose(path, pose, "hand-eye calibration: test")
    assert np.allclose(load_station_config(path).camera_pose, pose, atol=1e-5)
    new = path.read_text()
    kept = [ln for ln in original.splitlines() if not ln.startswith(("position", "rotation"))]
    assert all(ln in new.splitlines() for ln in kept)
    he.write_camera_pose(path, pose, "hand-eye calibration: again")  # the old note is replaced, not stacked
    assert path.read_text().count("# hand-eye calibration") == 1


def test_a_station_file_without_camera_section_gets_one(tmp_path: Path) -> None:
    path = tmp_path / "station.toml"
    path.write_text("[station]\ncell_id = \"cell7\"\n")
    he.write_camera_pose(path, _perturbed_camera(), "hand-eye calibration: test")
    config = load_station_config(path)
    assert config.cell_id == "cell7" and np.allclose(config.camera_pose, _perturbed_camera(), atol=1e-5)


# ----------------------------------------------------------------------------------------- simulation


def test_the_simulated_camera_draws_the_carried_board_and_nothing_else_changes() -> None:
    from domain.catalogue.loader import load_box, load_shoe
    from hal.robot import HOME_Q, default_robot
    from hal.sim.board import FlangeBoard
    from hal.sim.render import Renderer
    from hal.sim.world import CellWorld
    from skills.ik import IkSolver

    shoe = load_shoe("sports")
    world = CellWorld(shoe, load_box(shoe.default_box), seed=4)
    world.reset("top+side", seed=4)
    plain = Renderer(seed=4, shoes=(shoe,)).render(world.snapshot())
    color, depth = world.render()  # no attachment: exactly the renderer's frame
    assert np.array_equal(color, plain[0]) and np.array_equal(depth, plain[1])

    spec = he.BoardSpec()
    tcp = he.choose_poses(spec, default_camera_pose(), K, 4)[1]
    q = IkSolver(default_robot()).solve(tcp, np.array(HOME_Q))
    world.on_arm_motion(np.zeros(1), q[None])
    world.flange_attachment = FlangeBoard(spec.board(), spec.mount)
    color, depth = world.render()
    view = he.detect_board(color, spec, K, default_robot().tcp_pose(q))
    assert isinstance(view, he.View) and len(view.object_points) == 24
    expected = np.linalg.inv(default_camera_pose()) @ tcp @ spec.mount
    assert _pose_error(view.camera_T_board, expected)[1] < 3.0
    board_depth = np.linalg.inv(default_camera_pose()) @ np.append((tcp @ spec.mount)[:3, :3] @ spec.centre
                                                                   + (tcp @ spec.mount)[:3, 3], 1.0)
    centre_px = view.image_points.mean(axis=0).round().astype(int)
    assert abs(int(depth[centre_px[1], centre_px[0]]) - 1000 * board_depth[2]) < 15  # depth sees the board


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_calibration_on_the_embedded_station_recovers_the_simulated_camera_pose() -> None:
    from cell.station import ZenohStation
    from hal.sim.board import FlangeBoard

    truth = _perturbed_camera()
    spec = he.BoardSpec()
    station = ZenohStation.embedded("sports", "sports", perception="oracle")
    try:
        assert station.host is not None
        station.host.world.camera_pose = truth  # the simulated camera is not where the station file says
        station.host.world.flange_attachment = FlangeBoard(spec.board(), spec.mount)
        rig = Rig(station.arm, station.gripper, station.camera, station.host.station.robot)
        q0 = np.array(station.arm.read_state().q)
        # aimed with the rough default pose, as a station file before calibration has it
        result = calibrate(rig, spec, default_camera_pose(), 10)
        assert np.allclose(station.arm.read_state().q, q0, atol=1e-3)  # back where it started
    finally:
        station.close()
    rot, trans = _pose_error(result.world_T_camera, truth)
    assert rot < 0.05 and trans < 1.0, (rot, trans)
    assert result.views == 10 and result.problems() == []


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_cell_calibrate_camera_writes_the_station_file_or_refuses_and_leaves_it(tmp_path: Path,
                                                                                capsys: pytest.CaptureFixture[str]
                                                                                ) -> None:
    path = tmp_path / "station.toml"
    path.write_text((REPO / "config" / "station" / "sim-remote.toml").read_text())
    before = path.read_text()
    assert main(["calibrate", "camera", "--sim", "--config", str(path), "--poses", "6",
                 "--max-translation-mm", "0.0001"]) == 1
    assert "refused, station file untouched" in capsys.readouterr().err
    assert path.read_text() == before
    assert main(["calibrate", "camera", "--sim", "--config", str(path), "--poses", "6"]) == 0
    rot, trans = _pose_error(load_station_config(path).camera_pose, default_camera_pose())
    assert rot < 0.05 and trans < 1.0
    assert "# hand-eye calibration: 6 views" in path.read_text()
