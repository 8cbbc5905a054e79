"""`cell calibrate camera`: eye-to-hand calibration of the fixed camera with a ChArUco board on the flange.

The command chooses N arm poses that show the board to the camera (cell.tools.hand_eye.choose_poses,
aimed with the station file's current camera pose), moves there one joint move at a time at reduced
speed through the normal planner and plan checks (skills.plan.PlanBuilder, skills.executor), takes a
frame at each, solves world_T_camera (cell.tools.hand_eye.solve) and writes it into the station file's
``[camera]`` with the residual as a comment, unless the residual is too large (then exit 1, the file
untouched). The arm goes back to where it started at the end, also after a failure.

``--config station.toml`` reaches that station and updates that file; ``--sim`` (or no ``--config``)
calibrates the embedded simulated station, whose camera draws the board the simulated arm carries
(hal.sim.board), and writes only if ``--config`` names a file to update.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from cell.tools import hand_eye as he
from domain.perceived import Perception
from hal.interfaces import Arm, Camera, DeviceError, Gripper
from hal.robot import RobotDescription, default_robot
from skills.checks import check_plan
from skills.executor import execute_plan
from skills.plan import ArmMotion, MotionPlan, PlanBuilder, SkillContext
from skills.results import SkillPlanningError, SkillStatus, planning
from skills.trajectory import TrajectoryError, joint_move_segment

DEFAULT_POSES = 12
DEFAULT_SPEED_SCALE = 0.2
"""A fifth of the robot's limits: the arm moves with an unusual payload into poses nobody has run before."""
MAX_SPEED_SCALE = 0.5


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "calibrate", help="calibrate the station: camera = hand-eye (ChArUco board on the flange)",
        description="Eye-to-hand calibration: moves the arm through poses that show a ChArUco board on the flange "
                    "to the fixed camera, solves the camera pose and writes it into the station file.")
    sub = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    c = sub.add_parser("camera", help="solve world_T_camera and write it into [camera] of the station file",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("--config", type=Path, default=None,
                   help="station file: the station to reach (unless --sim) and the file whose [camera] is updated")
    c.add_argument("--sim", action="store_true",
                   help="calibrate the embedded simulated station (the default without --config)")
    c.add_argument("--board", type=Path, default=None,
                   help="board file ([board] squares, square_m, marker_m, dictionary, position, rotation in the "
                        "TCP frame); default: 5x7 squares of 30 mm, 22 mm DICT_5X5_100 markers, centre 0.15 m along "
                        "TCP x, face up when the tool points down")
    c.add_argument("--poses", type=int, default=DEFAULT_POSES, help=f"views to collect (default {DEFAULT_POSES}, "
                   f"at least {he.MIN_POSES})")
    c.add_argument("--speed-scale", type=float, default=DEFAULT_SPEED_SCALE,
                   help=f"fraction of the joint limits the moves use (default {DEFAULT_SPEED_SCALE}, "
                        f"at most {MAX_SPEED_SCALE})")
    c.add_argument("--max-rotation-deg", type=float, default=he.MAX_ROTATION_DEG,
                   help=f"refuse above this RMS rotation residual (default {he.MAX_ROTATION_DEG})")
    c.add_argument("--max-translation-mm", type=float, default=he.MAX_TRANSLATION_MM,
                   help=f"refuse above this RMS translation residual (default {he.MAX_TRANSLATION_MM})")
    c.add_argument("--seed", type=int, default=0, help="seed of the pose choice (tilts and turns)")
    c.add_argument("--dry-run", action="store_true", help="solve and report, write nothing")
    c.add_argument("--json", action="store_true", help="print the result as one JSON object")
    c.set_defaults(func=run)


@dataclass(frozen=True)
class Rig:
    """What a calibration drives: the arm and its gripper (the executor needs both), the camera, the robot model."""

    arm: Arm
    gripper: Gripper
    camera: Camera
    robot: RobotDescription
    table_z: float = 0.0


def collect_views(rig: Rig, spec: he.BoardSpec, world_T_camera_guess: NDArray[np.float64], n: int, *,
                  speed_scale: float = DEFAULT_SPEED_SCALE, seed: int = 0, capture_timeout_s: float = 5.0,
                  log: Callable[[str], None] = lambda _: None) -> list[he.View]:
    """Move through up to 2n chosen poses until ``n`` views of the board are taken; the arm ends where it began.

    A pose the planner or its checks refuse, or whose frame shows no board, is skipped (and logged).
    Raises CalibrationError if a motion fails on the arm (nothing is moved after that but the way back).
    """
    intrinsics = rig.camera.info().intrinsics
    q_start = np.asarray(rig.arm.read_state().q, dtype=float)
    views: list[he.View] = []
    try:
        for i, target in enumerate(he.choose_poses(spec, world_T_camera_guess, intrinsics, 2 * n, seed=seed)):
            if len(views) >= n:
                break
            if not _move(rig, target, f"calibration pose {i + 1}", speed_scale, log):
                continue
            q = np.asarray(rig.arm.read_state().q, dtype=float)
            frame = rig.camera.read(timeout=capture_timeout_s)
            view = he.detect_board(frame.color, spec, intrinsics, rig.robot.tcp_pose(q))
            if isinstance(view, str):
                log(f"pose {i + 1}: {view}; skipped")
                continue
            views.append(view)
            log(f"pose {i + 1}: {len(view.object_points)} corners, board pose reprojects to "
                f"{view.reprojection_px:.2f} px RMS")
    finally:
        _back(rig, q_start, speed_scale, log)
    return views


def _plan_pose(rig: Rig, pose: NDArray[np.float64], purpose: str, speed_scale: float) -> MotionPlan:
    """One joint move to the IK solution nearest the arm, through the planners' checks (SkillPlanningError)."""
    q = np.asarray(rig.arm.read_state().q, dtype=float)
    builder = PlanBuilder(SkillContext(Perception(), q, rig.robot, rig.table_z), "calibrate_camera", speed_scale)
    builder.joint_to(pose, purpose)
    return builder.build("board in view of the camera")


def _plan_joints(rig: Rig, q_target: NDArray[np.float64], purpose: str, speed_scale: float) -> MotionPlan:
    """One joint move to ``q_target``, checked like every plan (SkillPlanningError naming the problems)."""
    q = np.asarray(rig.arm.read_state().q, dtype=float)
    segment = joint_move_segment(q, q_target, rig.robot.limits, speed_scale)
    plan = MotionPlan("calibrate_camera", (ArmMotion(segment, purpose),), "arm back", segment.duration)
    problems = check_plan(plan, rig.robot, table_z=rig.table_z, q_start=q)
    if problems:
        raise planning(f"calibrate_camera: {purpose}: " + "; ".join(problems[:3]))
    return plan


def _move(rig: Rig, pose: NDArray[np.float64], purpose: str, speed_scale: float,
          log: Callable[[str], None]) -> bool:
    """Plan and run one checked joint move to the TCP ``pose``; False if refused by the planner (skipped)."""
    try:
        plan = _plan_pose(rig, pose, purpose, speed_scale)
    except SkillPlanningError as exc:
        log(f"{purpose}: not planned ({exc}); skipped")
        return False
    result = execute_plan(plan, rig.arm, rig.gripper)
    if result.status is not SkillStatus.SUCCESS:
        raise he.CalibrationError(f"{purpose}: the arm did not complete the move: {result.message}")
    return True


def _back(rig: Rig, q_start: NDArray[np.float64], speed_scale: float, log: Callable[[str], None]) -> None:
    try:
        q = np.asarray(rig.arm.read_state().q, dtype=float)
        if float(np.max(np.abs(q - q_start))) < 1e-3:
            return
        result = execute_plan(_plan_joints(rig, q_start, "back to the start", speed_scale), rig.arm,
                              rig.gripper)
        if result.status is not SkillStatus.SUCCESS:
            log(f"could not move back to the start configuration: {result.message}")
    except (SkillPlanningError, TrajectoryError, DeviceError, ValueError) as exc:
        log(f"could not move back to the start configuration: {exc}")


def calibrate(rig: Rig, spec: he.BoardSpec, world_T_camera_guess: NDArray[np.float64], n: int = DEFAULT_POSES, *,
              speed_scale: float = DEFAULT_SPEED_SCALE, seed: int = 0,
              log: Callable[[str], None] = lambda _: None) -> he.HandEyeResult:
    """Collect the views and solve; raises CalibrationError (too few views, a failed move, no solution)."""
    views = collect_views(rig, spec, world_T_camera_guess, n, speed_scale=speed_scale, seed=seed, log=log)
    return he.solve(views, spec, rig.camera.info().intrinsics)


@contextmanager
def _station_rig(args: argparse.Namespace, spec: he.BoardSpec) -> Iterator[tuple[Rig, NDArray[np.float64], str]]:
    """The rig of the station asked for, the camera pose it has now, and its description."""
    from cell.config import StationConfig, load_station_config

    config = load_station_config(args.config) if args.config is not None else StationConfig()
    if args.sim or args.config is None:
        from cell.station import ZenohStation
        from domain.catalogue import default_shoe, load_shoe
        from hal.sim.board import FlangeBoard

        shoe = default_shoe()
        station = ZenohStation.embedded(shoe, load_shoe(shoe).default_box, perception="oracle")
        try:
            assert station.host is not None
            station.host.world.flange_attachment = FlangeBoard(spec.board(), spec.mount)
            robot = station.host.station.robot
            yield (Rig(station.arm, station.gripper, station.camera, robot, station.host.world.table_z),
                   config.camera_pose, station.description)
        finally:
            station.close()
        return
    from hal.transport.clients import ZenohArm, ZenohCamera, ZenohDevice, ZenohGripper, connect_all
    from hal.transport.config import open_session

    session = open_session(config.zenoh())
    t = config.timeouts
    clients: list[ZenohDevice] = []
    try:
        arm, gripper = ZenohArm(session, config.keys, t.command_s), ZenohGripper(session, config.keys, t.command_s)
        camera = ZenohCamera(session, config.keys, max(t.command_s, t.capture_s))
        wanted: list[ZenohDevice] = [arm, gripper, camera]
        connect_all(wanted, clients, t.device_wait_s, "is the station (cell devices) running and reachable?")
        yield (Rig(arm, gripper, camera, default_robot(), config.table_z), config.camera_pose,
               f"station {config.keys.prefix} of {args.config}")
    finally:
        for client in reversed(clients):
            client.close()
        session.close()  # type: ignore[no-untyped-call]


def run(args: argparse.Namespace) -> int:
    def say(text: str) -> None:
        print(text, file=sys.stderr if args.json else sys.stdout, flush=True)

    if args.poses < he.MIN_POSES:
        print(f"--poses {args.poses}: need at least {he.MIN_POSES}", file=sys.stderr)
        return 2
    if not 0.0 < args.speed_scale <= MAX_SPEED_SCALE:
        print(f"--speed-scale {args.speed_scale}: calibration moves at reduced speed, 0 < s <= {MAX_SPEED_SCALE}",
              file=sys.stderr)
        return 2
    try:
        spec = he.load_board(args.board) if args.board is not None else he.BoardSpec()
    except (he.CalibrationError, ValueError) as exc:
        print(f"board: {exc}", file=sys.stderr)
        return 2
    try:
        with _station_rig(args, spec) as (rig, guess, description):
            say(f"calibrating the camera of {description}: {args.poses} views at speed scale {args.speed_scale}")
            result = calibrate(rig, spec, guess, args.poses, speed_scale=args.speed_scale, seed=args.seed, log=say)
    except he.CalibrationError as exc:
        print(f"calibration failed: {exc}", file=sys.stderr)
        return 1
    except (OSError, ValueError, ConnectionError, DeviceError) as exc:
        print(f"calibrate camera: {exc}", file=sys.stderr)
        return 2
    problems = result.problems(args.max_rotation_deg, args.max_translation_mm)
    p = result.world_T_camera[:3, 3]
    say(f"world_T_camera position [{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}] m from {result.views} views; residual "
        f"{result.rotation_rms_deg:.3f} deg / {result.translation_rms_mm:.2f} mm RMS (max {result.rotation_max_deg:.3f}"
        f" deg / {result.translation_max_mm:.2f} mm), corners {result.reprojection_rms_px:.2f} px RMS")
    written: str | None = None
    if not problems and args.config is not None and not args.dry_run:
        note = (f"hand-eye calibration: {result.views} views, residual {result.rotation_rms_deg:.3f} deg / "
                f"{result.translation_rms_mm:.2f} mm RMS, corners {result.reprojection_rms_px:.2f} px RMS")
        try:
            he.write_camera_pose(args.config, result.world_T_camera, note)
            written = str(args.config)
        except (he.CalibrationError, OSError) as exc:
            problems.append(str(exc))
    if args.json:
        print(json.dumps({**result.to_json(), "accepted": not problems, "problems": problems, "written": written}))
    if problems:
        print("refused, station file untouched: " + "; ".join(problems), file=sys.stderr)
        return 1
    say(f"written to {written}" if written else "not written (no --config, or --dry-run)")
    return 0
