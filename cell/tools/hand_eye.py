"""Eye-to-hand calibration of the fixed camera: a ChArUco board on the flange seen from N arm poses.

Why: perception maps every pixel into the robot base frame through ``world_T_camera`` (the station
file's ``[camera]``); a few mm or a fraction of a degree wrong there puts every grasp off by as much.
The camera is fixed above the table, so the board rides on the arm (``tcp_T_board``, roughly known
from the mount) and each pose i gives one equation

    world_T_tcp_i @ tcp_T_board = world_T_camera @ camera_T_board_i

with world_T_tcp_i from the arm's forward kinematics and camera_T_board_i from ``cv2.solvePnP`` on
the ChArUco corners (``cv2.aruco.CharucoDetector``). :func:`solve` gets both unknowns with
``cv2.calibrateRobotWorldHandEye`` (OpenCV's "world" is our camera, its "camera" our board: both are
rigid to the base and the gripper respectively), then refines them jointly on the corners'
reprojection error, the quantity the detector measures. The residual of each pose's equation
(rotation deg, translation mm at the board centre) says whether the result can be trusted.

Everything here is pure (numbers in, numbers out) except :func:`write_camera_pose`; moving the arm
and capturing frames is the command's business (cell/commands/calibrate.py).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hal.messages import CameraIntrinsics

MIN_CORNERS = 8
"""ChArUco corners a view needs for its pose (6 is OpenCV's minimum; 8 keeps a partial view well posed)."""
MIN_POSES = 6
"""Views the solve needs: rotations about at least two distinct axes, with margin for views lost."""
MAX_ROTATION_DEG = 0.5
MAX_TRANSLATION_MM = 5.0
"""Default refusal thresholds on the RMS residual: a D415 at 0.5 m sees a 30 mm square over ~35 px, so a
sound calibration is well under these; a worse one means a wrong board spec, mount or intrinsics."""


class CalibrationError(Exception):
    """A calibration that cannot be done or trusted; the message names why and what to check."""


Matrix = NDArray[np.float64]


def _pose(rotation: ArrayLike, translation: ArrayLike) -> Matrix:
    m = np.eye(4)
    m[:3, :3] = np.asarray(rotation, dtype=float)
    m[:3, 3] = np.ravel(np.asarray(translation, dtype=float))
    return m


def _rvec_pose(rvec: ArrayLike, tvec: ArrayLike) -> Matrix:
    return _pose(cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3))[0], tvec)


def _rvec(pose: Matrix) -> Matrix:
    return np.asarray(cv2.Rodrigues(np.asarray(pose[:3, :3], dtype=float))[0], dtype=float).ravel()


def rotation_angle_deg(rotation: Matrix) -> float:
    """The angle (deg) of a rotation matrix."""
    c = (float(np.trace(rotation)) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


# ----------------------------------------------------------------------------------------- the board


def _default_tcp_T_board() -> tuple[tuple[float, ...], ...]:
    # Board centre 0.15 m along the TCP's x (clear of the fingers), in the TCP's xy plane, printed face
    # looking along -z_tcp: up at the camera when the tool points down. Board frame = TCP frame rotated 0.
    m = _pose(np.eye(3), np.array([0.15 - 0.075, -0.105, 0.0]))
    return tuple(tuple(float(x) for x in r) for r in m)


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board and where it is mounted: ``tcp_T_board`` places OpenCV's board frame in the TCP frame.

    The board frame's origin is the chessboard's outer corner next to marker 0, x along the columns,
    y along the rows, z into the board (the printed face looks along -z). The mount is only a first
    guess for the solve (it is estimated too); the squares, marker size and dictionary must be exact.
    """

    squares: tuple[int, int] = (5, 7)
    square_m: float = 0.03
    marker_m: float = 0.022
    dictionary: str = "DICT_5X5_100"
    tcp_T_board: tuple[tuple[float, ...], ...] = field(default_factory=_default_tcp_T_board)

    def __post_init__(self) -> None:
        cols, rows = self.squares
        if cols < 3 or rows < 3:
            raise ValueError(f"board squares {self.squares}: need at least 3 x 3 squares")
        if not 0.0 < self.marker_m < self.square_m:
            raise ValueError(f"board marker_m {self.marker_m} must be positive and smaller than square_m "
                             f"{self.square_m}")
        if not hasattr(cv2.aruco, self.dictionary) or not self.dictionary.startswith("DICT_"):
            raise ValueError(f"board dictionary {self.dictionary!r} is not an OpenCV ArUco dictionary "
                             "(e.g. DICT_5X5_100, DICT_4X4_50)")
        markers = (cols * rows) // 2
        size = len(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)).bytesList)
        if markers > size:
            raise ValueError(f"board {cols}x{rows} needs {markers} markers but {self.dictionary} has {size}")
        m = np.array(self.tcp_T_board, dtype=float)
        if m.shape != (4, 4) or not np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-4) \
                or np.linalg.det(m[:3, :3]) < 0 or not np.allclose(m[3], [0, 0, 0, 1]):
            raise ValueError("board tcp_T_board: not a rigid transform (rotation orthonormal, det +1)")

    def board(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square_m, self.marker_m, dictionary)

    @property
    def mount(self) -> Matrix:
        return np.array(self.tcp_T_board, dtype=float)

    @property
    def centre(self) -> Matrix:
        """The board centre in the board frame."""
        return np.array([self.squares[0] * self.square_m / 2, self.squares[1] * self.square_m / 2, 0.0])


def load_board(path: str | Path) -> BoardSpec:
    """A board file: TOML ``[board]`` with ``squares = [cols, rows]``, ``square_m``, ``marker_m``,
    ``dictionary``, ``position`` (board-frame origin in the TCP frame, m) and ``rotation`` (3x3 rows).

    Raises CalibrationError naming the file, the key and the problem.
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CalibrationError(f"board file {str(path)!r} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{path}: not valid TOML: {exc}") from exc
    table = raw.get("board")
    extra = sorted(set(raw) - {"board"})
    if not isinstance(table, dict) or extra:
        raise CalibrationError(f"{path}: expected one [board] table" + (f" (unknown: {', '.join(extra)})"
                                                                       if extra else ""))
    known = {"squares", "square_m", "marker_m", "dictionary", "position", "rotation"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise CalibrationError(f"{path}: board.{unknown[0]}: unknown key (known: {', '.join(sorted(known))})")
    default = BoardSpec()
    mount = default.mount
    kwargs: dict[str, Any] = {}
    try:
        if "squares" in table:
            sq = table["squares"]
            if not (isinstance(sq, list) and len(sq) == 2 and all(isinstance(v, int) for v in sq)):
                raise ValueError(f"board.squares: expected [cols, rows] integers, got {sq!r}")
            kwargs["squares"] = (sq[0], sq[1])
        for key in ("square_m", "marker_m"):
            if key in table:
                v = table[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.001 <= v <= 1.0:
                    raise ValueError(f"board.{key}: expected metres in 0.001..1, got {v!r}")
                kwargs[key] = float(v)
        if "dictionary" in table:
            kwargs["dictionary"] = str(table["dictionary"])
        if "position" in table:
            mount[:3, 3] = np.array(table["position"], dtype=float).reshape(3)
        if "rotation" in table:
            mount[:3, :3] = np.array(table["rotation"], dtype=float).reshape(3, 3)
        kwargs["tcp_T_board"] = tuple(tuple(float(x) for x in r) for r in mount)
        return BoardSpec(**kwargs)
    except (ValueError, TypeError) as exc:
        raise CalibrationError(f"{path}: {exc}") from exc


# ----------------------------------------------------------------------------------------- poses


def choose_poses(spec: BoardSpec, world_T_camera: Matrix, intrinsics: CameraIntrinsics, n: int, *,
                 distance_m: tuple[float, float] = (0.45, 0.62), max_tilt_deg: float = 25.0,
                 max_yaw_deg: float = 35.0, field: float = 0.45, seed: int = 0) -> list[Matrix]:
    """``n`` TCP targets (4x4, base frame) that show the board to the camera, spread in position and tilt.

    The board centre goes on a camera ray within the central ``field`` of the image at a distance in
    ``distance_m``; its face looks back at the camera, tilted by up to ``max_tilt_deg`` about an axis
    that turns around the view (so the rotations differ in axis, which the solve needs) and turned by
    up to ``max_yaw_deg`` about its normal. Deterministic for a ``seed`` (the ``world_T_camera`` given is
    the station's current, rough value: only where to aim depends on it).
    """
    if n < 1:
        raise ValueError(f"pose count must be positive, got {n}")
    rng = np.random.default_rng(seed)
    k = intrinsics
    cam_R, cam_t = world_T_camera[:3, :3], world_T_camera[:3, 3]
    inv_mount = np.linalg.inv(spec.mount)
    golden = math.pi * (3.0 - math.sqrt(5.0))
    targets: list[Matrix] = []
    for i in range(n):
        # a spiral over the central image area: positions spread evenly, tilt axes turning
        r = math.sqrt((i + 0.5) / n)
        a = i * golden
        u = k.cx + field * 0.5 * k.width * r * math.cos(a)
        v = k.cy + field * 0.5 * k.height * r * math.sin(a)
        d = distance_m[0] + (distance_m[1] - distance_m[0]) * ((i * 0.618034) % 1.0)
        ray = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
        centre = cam_t + cam_R @ (ray / np.linalg.norm(ray) * d)
        face = cam_t - centre
        face /= np.linalg.norm(face)  # the printed face's normal (-z_board) points at the camera
        tilt_axis = np.cross(face, cam_R @ np.array([math.cos(a + 1.0), math.sin(a + 1.0), 0.0]))
        tilt_axis /= max(float(np.linalg.norm(tilt_axis)), 1e-9)
        tilt = math.radians(max_tilt_deg) * (0.5 + 0.5 * rng.random())
        face = cv2.Rodrigues(tilt_axis * tilt)[0] @ face
        z = -face
        x_ref = np.array([0.0, -1.0, 0.0])  # board x along the home TCP's x (base -y)
        x = x_ref - (x_ref @ z) * z
        x /= np.linalg.norm(x)
        yaw = math.radians(max_yaw_deg) * (2.0 * rng.random() - 1.0)
        x = cv2.Rodrigues(z * yaw)[0] @ x
        rotation = np.column_stack([x, np.cross(z, x), z])
        world_T_board = _pose(rotation, centre - rotation @ spec.centre)
        targets.append(world_T_board @ inv_mount)
    return targets


# ----------------------------------------------------------------------------------------- detection


@dataclass(frozen=True)
class View:
    """One usable view: where the arm was (``world_T_tcp``), the board's corners and the board pose from them."""

    world_T_tcp: Matrix
    object_points: Matrix  # N x 3, board frame
    image_points: Matrix  # N x 2, pixels
    camera_T_board: Matrix
    reprojection_px: float


def detect_board(image_rgb: NDArray[np.uint8], spec: BoardSpec, intrinsics: CameraIntrinsics,
                 world_T_tcp: Matrix, detector: cv2.aruco.CharucoDetector | None = None) -> View | str:
    """The board's view in one colour frame, or a text saying why the frame is unusable."""
    board = spec.board()
    detector = detector or cv2.aruco.CharucoDetector(board)
    gray = cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = detector.detectBoard(gray)
    found = 0 if ids is None else len(ids)
    if found < MIN_CORNERS:
        return f"board not found: {found} ChArUco corners (need {MIN_CORNERS})"
    matched_obj, matched_img = board.matchImagePoints(list(corners), ids)
    obj: Matrix = np.asarray(matched_obj, dtype=float).reshape(-1, 3)
    img: Matrix = np.asarray(matched_img, dtype=float).reshape(-1, 2)
    k, dist = intrinsics.matrix(), np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return "solvePnP found no board pose"
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, dist, rvec, tvec)
    proj = cv2.projectPoints(obj, rvec, tvec, k, dist)[0].reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((proj - img) ** 2, axis=1))))
    return View(np.asarray(world_T_tcp, float), obj, img, _rvec_pose(rvec, tvec), rms)


# ----------------------------------------------------------------------------------------- solve


@dataclass(frozen=True)
class HandEyeResult:
    """The solve: ``world_T_camera``, ``tcp_T_board`` and how well every view agrees with them."""

    world_T_camera: Matrix
    tcp_T_board: Matrix
    rotation_rms_deg: float
    translation_rms_mm: float
    rotation_max_deg: float
    translation_max_mm: float
    reprojection_rms_px: float
    views: int

    def problems(self, max_rotation_deg: float = MAX_ROTATION_DEG,
                 max_translation_mm: float = MAX_TRANSLATION_MM) -> list[str]:
        """Why this result must not be written (empty: it may)."""
        out = []
        if not self.rotation_rms_deg <= max_rotation_deg:
            out.append(f"rotation residual {self.rotation_rms_deg:.3f} deg RMS exceeds {max_rotation_deg} deg")
        if not self.translation_rms_mm <= max_translation_mm:
            out.append(f"translation residual {self.translation_rms_mm:.2f} mm RMS exceeds {max_translation_mm} mm")
        return out

    def to_json(self) -> dict[str, Any]:
        return {"world_T_camera": self.world_T_camera.tolist(), "tcp_T_board": self.tcp_T_board.tolist(),
                "rotation_rms_deg": self.rotation_rms_deg, "translation_rms_mm": self.translation_rms_mm,
                "rotation_max_deg": self.rotation_max_deg, "translation_max_mm": self.translation_max_mm,
                "reprojection_rms_px": self.reprojection_rms_px, "views": self.views}


def residuals(views: list[View], world_T_camera: Matrix, tcp_T_board: Matrix, centre: Matrix
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per view: the angle (deg) and the board-centre distance (mm) between the two sides of the equation."""
    rot, trans = [], []
    p = np.append(centre, 1.0)
    for view in views:
        by_arm = view.world_T_tcp @ tcp_T_board
        by_camera = world_T_camera @ view.camera_T_board
        rot.append(rotation_angle_deg(by_arm[:3, :3].T @ by_camera[:3, :3]))
        trans.append(1000.0 * float(np.linalg.norm((by_arm @ p - by_camera @ p)[:3])))
    return np.array(rot), np.array(trans)


def _initial(views: list[View]) -> tuple[Matrix, Matrix]:
    """OpenCV's closed form: our camera is its "world" (fixed to the base), our board its "camera" (on the gripper)."""
    board_T_camera = [np.linalg.inv(v.camera_T_board) for v in views]
    tcp_T_world = [np.linalg.inv(v.world_T_tcp) for v in views]
    r_b2w, t_b2w, r_g2c, t_g2c = cv2.calibrateRobotWorldHandEye(
        [m[:3, :3] for m in board_T_camera], [m[:3, 3].reshape(3, 1) for m in board_T_camera],
        [m[:3, :3] for m in tcp_T_world], [m[:3, 3].reshape(3, 1) for m in tcp_T_world],
        method=cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH)
    camera_T_world = _pose(r_b2w, t_b2w)  # OpenCV's base2world: robot base -> our camera
    board_T_tcp = _pose(r_g2c, t_g2c)  # OpenCV's gripper2cam: TCP -> our board
    return np.asarray(np.linalg.inv(camera_T_world), float), np.asarray(np.linalg.inv(board_T_tcp), float)


def _reprojection(params: Matrix, views: list[View], k: Matrix) -> Matrix:
    """Pixel residuals of every corner with world_T_camera and tcp_T_board from 12 parameters."""
    world_T_camera = _rvec_pose(params[:3], params[3:6])
    tcp_T_board = _rvec_pose(params[6:9], params[9:12])
    camera_T_world = np.linalg.inv(world_T_camera)
    out = []
    for v in views:
        m = camera_T_world @ v.world_T_tcp @ tcp_T_board
        pc = v.object_points @ m[:3, :3].T + m[:3, 3]
        z = np.maximum(pc[:, 2:3], 1e-6)
        px = (pc[:, :2] / z) * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
        out.append((px - v.image_points).ravel())
    return np.concatenate(out)


def _refine(world_T_camera: Matrix, tcp_T_board: Matrix, views: list[View], k: Matrix,
            iterations: int = 30) -> tuple[Matrix, Matrix, float]:
    """Levenberg-Marquardt on all corners' reprojection error, both unknowns together; returns the RMS (px)."""
    x = np.concatenate([_rvec(world_T_camera), world_T_camera[:3, 3], _rvec(tcp_T_board), tcp_T_board[:3, 3]])
    r = _reprojection(x, views, k)
    cost, lam = float(r @ r), 1e-3
    steps = np.array([1e-6] * 3 + [1e-7] * 3 + [1e-6] * 3 + [1e-7] * 3)
    for _ in range(iterations):
        jac = np.empty((len(r), 12))
        for j in range(12):
            dx = np.zeros(12)
            dx[j] = steps[j]
            jac[:, j] = (_reprojection(x + dx, views, k) - _reprojection(x - dx, views, k)) / (2 * steps[j])
        jtj, jtr = jac.T @ jac, jac.T @ r
        while True:
            delta = np.linalg.solve(jtj + lam * np.diag(np.diag(jtj)), -jtr)
            r_new = _reprojection(x + delta, views, k)
            if float(r_new @ r_new) < cost:
                x, r, cost, lam = x + delta, r_new, float(r_new @ r_new), max(lam / 10, 1e-9)
                break
            lam *= 10
            if lam > 1e8:
                break
        if lam > 1e8 or float(np.max(np.abs(delta))) < 1e-10:
            break
    rms = float(np.sqrt(cost / (len(r) / 2)))
    return _rvec_pose(x[:3], x[3:6]), _rvec_pose(x[6:9], x[9:12]), rms


def solve(views: list[View], spec: BoardSpec, intrinsics: CameraIntrinsics) -> HandEyeResult:
    """world_T_camera and tcp_T_board from the views; CalibrationError if there are too few to solve."""
    if len(views) < MIN_POSES:
        raise CalibrationError(f"only {len(views)} usable views of the board (need {MIN_POSES}): check that the "
                               "board is mounted as configured and in view of the camera")
    world_T_camera, tcp_T_board = _initial(views)
    if not (np.all(np.isfinite(world_T_camera)) and np.all(np.isfinite(tcp_T_board))):
        raise CalibrationError("calibrateRobotWorldHandEye gave no finite solution: the views' rotations are "
                               "too alike (they must turn about different axes)")
    world_T_camera, tcp_T_board, rms_px = _refine(world_T_camera, tcp_T_board, views, intrinsics.matrix())
    rot, trans = residuals(views, world_T_camera, tcp_T_board, spec.centre)
    return HandEyeResult(world_T_camera, tcp_T_board, float(np.sqrt(np.mean(rot ** 2))),
                         float(np.sqrt(np.mean(trans ** 2))), float(rot.max()), float(trans.max()), rms_px,
                         len(views))


# ----------------------------------------------------------------------------------------- station file


_SECTION = re.compile(r"^\s*\[([^\]]+)\]\s*(#.*)?$")


def camera_section_text(world_T_camera: Matrix) -> tuple[str, str]:
    """The ``position = ...`` and ``rotation = ...`` lines of a camera pose."""
    p = world_T_camera[:3, 3]
    rows = ", ".join("[" + ", ".join(f"{v:.6f}" for v in r) + "]" for r in world_T_camera[:3, :3])
    return (f"position = [{', '.join(f'{v:.6f}' for v in p)}]", f"rotation = [{rows}]")


def _value_end(lines: list[str], start: int) -> int:
    """Index past the last line of the TOML value that starts on ``lines[start]`` (arrays may span lines)."""
    depth, i = 0, start
    while i < len(lines):
        text = lines[i].split("#", 1)[0]
        depth += text.count("[") - text.count("]")
        i += 1
        if depth <= 0:
            return i
    return i


def update_camera_text(text: str, world_T_camera: Matrix, note: str) -> str:
    """``text`` (a station file) with ``[camera] position``/``rotation`` set; every other line kept.

    ``note`` becomes a comment line above them (the calibration's residual), replacing an earlier one.
    """
    position, rotation = camera_section_text(world_T_camera)
    comment = f"# {note}"
    lines = text.splitlines()
    start = next((i for i, ln in enumerate(lines) if (m := _SECTION.match(ln)) and m.group(1).strip() == "camera"),
                 None)
    if start is None:
        tail = [] if not lines or lines[-1].strip() == "" else [""]
        return "\n".join(lines + tail + ["[camera]", comment, position, rotation]) + "\n"
    end = next((i for i in range(start + 1, len(lines)) if _SECTION.match(lines[i])), len(lines))
    body: list[str] = []
    i = start + 1
    while i < end:
        key = lines[i].split("=", 1)[0].strip()
        if key in ("position", "rotation"):
            i = _value_end(lines, i)
            continue
        if lines[i].startswith("# hand-eye calibration"):
            i += 1
            continue
        body.append(lines[i])
        i += 1
    while body and body[-1].strip() == "":
        body.pop()
    new = lines[:start + 1] + [comment, position, rotation] + body + ([""] if end < len(lines) else []) + lines[end:]
    return "\n".join(new) + "\n"


def write_camera_pose(path: Path, world_T_camera: Matrix, note: str) -> None:
    """Write the camera pose into the station file ``path``, atomically, after checking the new file loads.

    Raises CalibrationError (the file untouched) if the rewritten file would not load as a station config.
    """
    from cell.config import StationConfigError, load_station_config

    text = path.read_text(encoding="utf-8")
    new = update_camera_text(text, world_T_camera, note)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(new)
        try:
            loaded = load_station_config(tmp)
        except (StationConfigError, FileNotFoundError) as exc:
            raise CalibrationError(f"{path}: the updated station file would not load, left untouched: {exc}") from exc
        if not np.allclose(loaded.camera_pose, world_T_camera, atol=1e-5):
            raise CalibrationError(f"{path}: the updated station file does not read back the calibrated pose "
                                   "(is [camera] set twice?), left untouched")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
