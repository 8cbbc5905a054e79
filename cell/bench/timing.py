"""Where a packing cycle's wall time goes: capture, perception, tree ticks, planning, transport.

Runs pairs on the embedded station (simulated devices served over zenoh on loopback, reached only
through the HAL clients: the product's own path) with timing proxies around the camera, the
perceiver and the skill planners, and the runtime's gate/tick hooks around each tree tick. The
controller's overhead is what it spends deciding (capture + perception + planning + ticks outside
the skills' own execution) as a share of the robot's motion time.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from behaviours.decisions import Step
from behaviours.perceive import CameraPerception, FramePerceiver, FrameReader, PerceptionSource, expect_pair
from behaviours.world_model import PackParams
from cell.bench.stats import mean, percentile
from cell.runtime.contracts import RunningSkill, SkillRunner
from domain.catalogue import load_shoe
from domain.perceived import Perception
from hal.messages import RgbdFrame
from skills.plan import MotionPlan

if TYPE_CHECKING:
    from cell.station import ZenohStation
    from perception.prior import ShoePrior

CAPTURE = "capture (camera/capture over zenoh)"
PERCEPTION = "perception (detect + keypoints + box)"
ORACLE = "perception (oracle)"
PLANNING = "planning (IK + trajectories + checks)"
TICK = "tree tick (incl. planning in initialise)"


class _Timer:
    """Collects durations (ms) per stage name."""

    def __init__(self) -> None:
        self.samples: dict[str, list[float]] = defaultdict(list)

    def time(self, stage: str, t0: float) -> None:
        """Record the time since ``t0`` (time.perf_counter()) under ``stage``."""
        self.samples[stage].append(1000.0 * (time.perf_counter() - t0))

    def summary(self) -> dict[str, dict[str, float]]:
        return {stage: {"n": float(len(v)), "median_ms": percentile(v, 50), "p99_ms": percentile(v, 99),
                        "total_ms": sum(v)} for stage, v in self.samples.items()}


class _TimedCamera:
    """The perception's camera, each ``read`` timed as CAPTURE."""

    def __init__(self, camera: FrameReader, timer: _Timer) -> None:
        self.camera, self.timer = camera, timer

    def read(self, timeout: float | None = None) -> RgbdFrame:
        t0 = time.perf_counter()
        try:
            return self.camera.read(timeout=timeout)
        finally:
            self.timer.time(CAPTURE, t0)


class _TimedPerceiver:
    """The KeypointNet perceiver, each ``perceive`` timed as PERCEPTION."""

    def __init__(self, perceiver: FramePerceiver, timer: _Timer) -> None:
        self.perceiver, self.timer = perceiver, timer

    def perceive(self, frame: RgbdFrame) -> Perception:
        t0 = time.perf_counter()
        try:
            return self.perceiver.perceive(frame)
        finally:
            self.timer.time(PERCEPTION, t0)

    def expect_pair(self, prior: ShoePrior | None) -> None:
        expect_pair(self.perceiver, prior)


class _TimedSource:
    """A perception source (the oracle), each ``perceive`` timed as ORACLE."""

    def __init__(self, source: PerceptionSource, timer: _Timer) -> None:
        self.source, self.timer = source, timer

    def perceive(self) -> Perception:
        t0 = time.perf_counter()
        try:
            return self.source.perceive()
        finally:
            self.timer.time(ORACLE, t0)


class _TimedSkills:
    """The station's skills, each ``plan`` timed as PLANNING."""

    def __init__(self, skills: SkillRunner, timer: _Timer) -> None:
        self.skills, self.timer = skills, timer

    def plan(self, step: Step, perception: Perception, params: PackParams) -> MotionPlan:
        t0 = time.perf_counter()
        try:
            return self.skills.plan(step, perception, params)
        finally:
            self.timer.time(PLANNING, t0)

    def start(self, plan: MotionPlan) -> RunningSkill:
        return self.skills.start(plan)

    def home(self, speed_scale: float = 0.5, tolerance: float = 1e-3, *,
             interrupted: Callable[[], str | None] | None = None) -> float:
        return self.skills.home(speed_scale, tolerance, interrupted=interrupted)


def time_pairs(shoe: str, combos: tuple[str, ...], seed: int, perception: str) -> dict[str, Any]:
    """Pack one pair per combination and return per-stage timings and the overhead share."""
    from cell.runtime.pairs import PairHooks, pack_pair
    from cell.station import ZenohStation
    from trees.loader import load_tree

    timer = _Timer()
    station = ZenohStation.embedded(shoe, load_shoe(shoe).default_box, seed=seed, perception=perception)
    try:
        source = station.perception
        if isinstance(source, CameraPerception):
            source.camera = _TimedCamera(source.camera, timer)
            source.perceiver = _TimedPerceiver(source.perceiver, timer)
        else:
            station.perception = _TimedSource(source, timer)
        station.skills = _TimedSkills(station.skills, timer)
        tick_started: list[float] = []

        def gate() -> None:
            tick_started.append(time.perf_counter())
            return None

        def tick(_root: Any) -> None:
            timer.time(TICK, tick_started[-1])

        tree = load_tree(shoe)
        robot_s, wall_s, packed = 0.0, 0.0, 0
        for i, combo in enumerate(combos):
            summary = pack_pair(station, tree, combo, seed + i, hooks=PairHooks(gate=gate, tick=tick))
            robot_s += summary["robot_time_s"]
            wall_s += summary["wall_time_s"]
            packed += bool(summary["success"])
        hal = _hal_latency(station)
    finally:
        station.close()
    stages = timer.summary()
    ticks = timer.samples[TICK]
    planning_ms = sum(timer.samples[PLANNING])
    poll_ticks = sorted(ticks)[: max(1, len(ticks) - len(timer.samples[PLANNING]))]
    decide_ms = sum(v["total_ms"] for k, v in stages.items() if not k.startswith("tree tick")) + sum(poll_ticks)
    return {"shoe": shoe, "perception": perception, "pairs": len(combos), "packed": packed, "stages": stages,
            "robot_time_s": robot_s, "wall_time_s": wall_s,
            "controller_overhead_share": decide_ms / 1000.0 / robot_s if robot_s else float("nan"),
            "tree_tick_poll_median_ms": percentile(poll_ticks, 50), "tree_tick_poll_p99_ms": percentile(poll_ticks, 99),
            "planning_total_ms": planning_ms, "hal": hal}


def _hal_latency(station: ZenohStation, n: int = 200) -> dict[str, float]:
    """Latencies seen through the zenoh HAL clients: reading the latest arm state (served from the
    client's arm/state subscription) and one camera/capture query round trip with a 640x480 frame."""
    reads = []
    for _ in range(n):
        t0 = time.perf_counter()
        station.arm.read_state()
        reads.append(1000.0 * (time.perf_counter() - t0))
    captures = []
    for _ in range(10):
        t0 = time.perf_counter()
        station.camera.read(timeout=5.0)
        captures.append(1000.0 * (time.perf_counter() - t0))
    return {"arm_state_read_median_ms": percentile(reads, 50), "arm_state_read_p99_ms": percentile(reads, 99),
            "capture_median_ms": percentile(captures, 50), "capture_mean_ms": mean(captures)}


def timing_markdown(result: dict[str, Any]) -> str:
    lines = [f"{result['pairs']} pairs of {result['shoe']} shoes ({result['packed']} packed), perception "
             f"{result['perception']}, robot motion {result['robot_time_s']:.1f} s, wall {result['wall_time_s']:.1f} s "
             "(simulated time runs as fast as the physics allows).", "",
             "| stage | calls | median (ms) | p99 (ms) | total (ms) |", "|---|---|---|---|---|"]
    for stage, s in sorted(result["stages"].items()):
        lines.append(f"| {stage} | {int(s['n'])} | {s['median_ms']:.2f} | {s['p99_ms']:.2f} | {s['total_ms']:.0f} |")
    share = result["controller_overhead_share"]
    tick = result["tree_tick_poll_median_ms"]
    hal = result["hal"]
    lines += ["",
              f"- Controller overhead (capture + perception + planning + polling ticks) per robot motion time: "
              f"**{100 * share:.2f}%** (goal < 5%: {'met' if share < 0.05 else 'not met'}).",
              f"- Full packing tree tick while a skill runs: median **{tick:.3f} ms**, p99 "
              f"{result['tree_tick_poll_p99_ms']:.3f} ms (goal < 1 ms: {'met' if tick < 1.0 else 'not met'}).",
              f"- HAL over zenoh: latest arm state read (subscription cache) median {hal['arm_state_read_median_ms']:.3f} ms, p99 "
              f"{hal['arm_state_read_p99_ms']:.3f} ms; one 640x480 RGB-D capture median {hal['capture_median_ms']:.1f} ms."]
    return "\n".join(lines)
