"""Bring-up checks of a real station: each device, where the drivers run, with a next step for each failure.

`cell doctor --config station.toml` runs :func:`examine` and prints its rows. Nothing here moves the
arm or switches a valve: the doctor reads (probes, identities, modes, a few frames) and judges. Every
wait has a timeout, and a robot whose ports accept and never answer costs one probe timeout per port:
ur_rtde is only ever built behind a probe, in the link's worker process.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from cell.config import StationConfig
from hal.drivers.realsense import RealsenseCamera
from hal.drivers.rtde_probe import probe_dashboard, probe_rtde
from hal.drivers.ur_arm import robot_mode
from hal.drivers.ur_link import URLink
from hal.interfaces import DeviceError
from hal.messages import ArmMode

PASS, FAIL, WARN, SKIP = "ok", "FAIL", "warn", "skip"


@dataclass(frozen=True)
class Finding:
    """One row of the doctor's table."""

    device: str
    check: str
    status: str
    detail: str
    next_step: str = ""

    @property
    def failed(self) -> bool:
        return self.status == FAIL


def examine(config: StationConfig, *, frames: int = 5) -> Iterator[Finding]:
    """Every check of every device the config names, in bring-up order (network, robot, gripper, camera)."""
    if config.simulated:
        yield Finding("station", "real devices", FAIL, "station.simulated is true",
                      "the doctor checks real devices: set station.simulated = false and add [arm], [gripper], "
                      "[realsense]")
        return
    link: URLink | None = None
    if config.arm is None:
        yield Finding("arm", "config", FAIL, "no [arm] table", "add [arm] host = \"<robot IP>\" (docs/station.md)")
    else:
        link = URLink(config.arm)
        yield from _arm(config, link)
    try:
        yield from _gripper(config, link)
    finally:
        if link is not None:
            link.close()
    yield from _camera(config, frames)
    yield from _extrinsics(config)


def _arm(config: StationConfig, link: URLink) -> Iterator[Finding]:
    assert config.arm is not None
    host, timeout = config.arm.host, config.arm.probe_timeout_s
    for name, probe in (("RTDE port 30004", probe_rtde), ("dashboard port 29999", probe_dashboard)):
        result = probe(host, timeout)
        if not result.ok:
            yield Finding("arm", name, FAIL, result.detail,
                          f"check the cable and the robot's IP (Settings > System > Network) is {host}; "
                          "the robot must be powered and booted")
            yield Finding("arm", "connect", SKIP, "not tried: the robot does not answer")
            return
        yield Finding("arm", name, PASS, result.detail)
    try:
        identity = link.connect()
    except DeviceError as exc:
        step = ("put the robot in remote control (pendant: the icon top right), power it on and release the brakes"
                "; only one program may drive the robot: stop `cell devices` first if it runs"
                if "serial" not in str(exc) else "fix [arm] serial or the address")
        yield Finding("arm", "connect", FAIL, str(exc), step)
        return
    yield Finding("arm", "identity", PASS, f"{identity.model} serial {identity.serial}, {identity.software}")
    if config.arm.serial is None:
        yield Finding("arm", "serial", WARN, "[arm] serial is not set: any robot at this address is accepted",
                      f'add serial = "{identity.serial}" to [arm]')
    snap = link.snapshot()
    mode, why = robot_mode(snap)
    if mode is ArmMode.IDLE:
        yield Finding("arm", "robot and safety mode", PASS, f"running, safety normal (mode {snap.safety_mode})")
    else:
        yield Finding("arm", "robot and safety mode", FAIL, f"{mode.value}: {why}",
                      "clear it on the teach pendant (release the e-stop, confirm the protective stop), "
                      "then run the doctor again")
    yield (Finding("arm", "control script", PASS, "running on the robot") if snap.program_running else
           Finding("arm", "control script", FAIL, "the ur_rtde control script is not running",
                   "the robot must be in remote control with no program running on the pendant"))
    first = snap.seq
    time.sleep(0.2)
    later = link.snapshot()
    rate = (later.seq - first) / 0.2
    expected = config.arm.rtde_frequency_hz
    yield (Finding("arm", "state stream", PASS, f"{rate:.0f} Hz (configured {expected:g} Hz)")
           if rate >= 0.5 * expected else
           Finding("arm", "state stream", FAIL, f"{rate:.0f} Hz, expected {expected:g} Hz",
                   "lower [arm] rtde_frequency_hz (CB3 robots run 125 Hz) or check the network for load"))
    q = np.array(later.q)
    limits_ok = bool(np.all(np.abs(q) <= 2 * np.pi))
    yield Finding("arm", "joint positions", PASS if limits_ok else FAIL,
                  f"q = {np.round(q, 3).tolist()} rad", "" if limits_ok else "a joint is beyond ±360°: move it on the pendant")


def _gripper(config: StationConfig, link: URLink | None) -> Iterator[Finding]:
    if config.gripper is None:
        yield Finding("gripper", "config", FAIL, "no [gripper] table",
                      'add [gripper] close_valve = "tool:0" (the output that inflates the fingers)')
        return
    if link is None or not link.is_open or link.lost is not None:
        yield Finding("gripper", "outputs", SKIP, "not read: the robot is not connected")
        return
    bits = link.snapshot().digital_out
    g = config.gripper
    valves = [("close valve", g.close_valve)] + ([("open valve", g.open_valve)] if g.open_valve else [])
    states = ", ".join(f"{name} ({out}) {'on' if bits >> out.bit & 1 else 'off'}" for name, out in valves)
    yield Finding("gripper", "outputs", PASS, f"{states}; digital outputs {bits:#x}")


def _camera(config: StationConfig, frames: int) -> Iterator[Finding]:
    if config.realsense is None:
        yield Finding("camera", "config", FAIL, "no [realsense] table",
                      'add [realsense] serial = "<serial>" (`rs-enumerate-devices -s` prints it)')
        return
    camera = RealsenseCamera(config.realsense)
    try:
        camera.connect()
    except DeviceError as exc:
        yield Finding("camera", "connect", FAIL, str(exc),
                      "plug the D415 into a USB 3 port (a USB 2 link cannot stream depth at this mode) and check "
                      "[realsense] serial")
        return
    try:
        info = camera.info()
        k = info.intrinsics
        plausible = 0.8 * k.width < k.fx < 2.5 * k.width and abs(k.cx - k.width / 2) < 0.1 * k.width
        yield Finding("camera", "intrinsics", PASS if plausible else FAIL,
                      f"{k.width}x{k.height} fx {k.fx:.1f} fy {k.fy:.1f} cx {k.cx:.1f} cy {k.cy:.1f}, depth unit "
                      f"{info.depth_scale * 1000:g} mm", "" if plausible else "recalibrate the camera (RealSense "
                      "Viewer: on-chip calibration)")
        yield from _frames(camera.read, frames)
    finally:
        camera.close()


def _frames(read: Callable[..., object], frames: int) -> Iterator[Finding]:
    got, errors = 0, []
    for _ in range(frames):
        try:
            read()
            got += 1
        except DeviceError as exc:
            errors.append(str(exc))
    yield (Finding("camera", "frames", PASS, f"{got}/{frames} fresh aligned frames") if got == frames else
           Finding("camera", "frames", FAIL, f"{got}/{frames} frames; {errors[0] if errors else ''}",
                   "check the USB cable and that no other program (realsense-viewer) holds the camera"))


def _extrinsics(config: StationConfig) -> Iterator[Finding]:
    pose = config.camera_pose
    height = pose[2, 3] - config.table_z
    looks_down = -pose[2, 2]  # the optical axis (camera z) against world -z
    calibrated = config.path is not None and "# hand-eye calibration" in config.path.read_text(encoding="utf-8")
    if not 0.3 <= height <= 2.5 or looks_down < np.cos(np.radians(45)):
        yield Finding("camera", "extrinsics", FAIL,
                      f"camera {height:.2f} m above the table, optical axis {np.degrees(np.arccos(np.clip(looks_down, -1, 1))):.0f}° "
                      "from straight down", "the camera is fixed above the table: run `cell calibrate camera --config ...`")
    elif not calibrated:
        yield Finding("camera", "extrinsics", WARN, f"[camera] pose plausible ({height:.2f} m above the table) but "
                      "not from a hand-eye calibration", "run `cell calibrate camera --config ...`")
    else:
        yield Finding("camera", "extrinsics", PASS, f"hand-eye calibrated, {height:.2f} m above the table")


def table(findings: list[Finding]) -> str:
    """The findings as an aligned text table, a next-step line under each failure."""
    rows = [(f.device, f.check, f.status, f.detail) for f in findings]
    widths = [max(len(r[i]) for r in rows + [("device", "check", "status", "")]) for i in range(3)]
    out = [f"{'device':<{widths[0]}}  {'check':<{widths[1]}}  {'status':<{widths[2]}}  detail"]
    for f in findings:
        out.append(f"{f.device:<{widths[0]}}  {f.check:<{widths[1]}}  {f.status:<{widths[2]}}  {f.detail}")
        if f.next_step and f.status in (FAIL, WARN):
            out.append(f"{'':<{widths[0] + widths[1] + widths[2] + 6}}-> {f.next_step}")
    return "\n".join(out)

