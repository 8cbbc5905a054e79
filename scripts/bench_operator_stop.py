"""Benchmark: how fast an operator's hold, suspend, stop or abort halts the arm, across three processes.

Starts `cell devices --sim` (real time) and `cell run --config ... --control ...` as child processes on
free loopback ports; this process is the operator and records every ``arm/state`` sample. Each trial
resets and starts the cell, waits until the arm is ``--into`` seconds into a motion of the pair (a
different motion each trial), sends the command and measures, per command:

- reply: command sent -> the controller's reply (the machine changed state);
- halted: command sent -> the first arm/state sample (arriving here) with joint speed 0 and the arm not
  moving: the stop request's trip (pair loop tick, cancel, arm/stop), the arm's control cycle, the
  state stream's period and its trip here;
- travel: how far the arm moved (max over joints, rad) after the command;
- rest: command sent -> the cell in its rest state (Held, Suspended, Stopped, Aborted), which waits
  for a state sample showing the arm halted.

Then it aborts and clears for the next trial. Prints median / p99 / max per command.

Usage: .venv/bin/python scripts/bench_operator_stop.py [--trials 8] [--commands hold,suspend,stop,abort]
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from cell.runtime.control import CellControlError, read_state, send_command
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace

REPO = Path(__file__).resolve().parents[1]
REST = {"hold": "Held", "suspend": "Suspended", "stop": "Stopped", "abort": "Aborted"}
GUARD_S = 60.0


class Samples:
    """(arrival monotonic time, q, max |qd|, mode) of every arm/state sample; the callback only appends."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, np.ndarray, float, str]] = []
        self.lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        s = json.loads(sample.payload.to_bytes())
        row = (time.monotonic(), np.asarray(s["q"]), float(np.max(np.abs(s["qd"]))), str(s["mode"]))
        with self.lock:
            self.rows.append(row)

    def after(self, t: float) -> list[tuple[float, np.ndarray, float, str]]:
        with self.lock:
            return [r for r in self.rows if r[0] >= t]


def until(predicate: object, what: str) -> None:
    deadline = time.monotonic() + GUARD_S
    while not predicate():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise SystemExit(f"bench: {what} did not happen within {GUARD_S} s")
        time.sleep(0.002)


def state_of(session: zenoh.Session, keys: KeySpace) -> str | None:
    try:
        return str(read_state(session, keys, timeout=1.0)["state"])
    except CellControlError:
        return None


def trial(session: zenoh.Session, keys: KeySpace, samples: Samples, command: str, motion: int,
          into_s: float) -> dict[str, float]:
    until(lambda: state_of(session, keys) == "Stopped", "Stopped")
    send_command(session, keys, "reset")
    until(lambda: state_of(session, keys) == "Idle", "Idle")
    started = time.monotonic()
    send_command(session, keys, "start")

    def moving_in(k: int) -> bool:
        starts, was = 0, False
        for _, _, speed, mode in samples.after(started):
            now = mode == "moving" and speed > 1e-6
            starts += now and not was
            was = now
        return starts >= k and was

    until(lambda: moving_in(motion), f"motion {motion}")
    time.sleep(into_s)
    sent = time.monotonic()
    reply = send_command(session, keys, command, timeout=5.0)
    replied = time.monotonic()
    if not reply.get("ok"):
        raise SystemExit(f"bench: {command} refused: {reply}")
    until(lambda: any(r[2] <= 1e-6 and r[3] != "moving" for r in samples.after(sent)), "the arm halting")
    halted = next(r for r in samples.after(sent) if r[2] <= 1e-6 and r[3] != "moving")
    until(lambda: state_of(session, keys) == REST[command], REST[command])
    rested = time.monotonic()
    first = samples.after(sent)[0]
    result = {"reply_ms": 1e3 * (replied - sent), "halted_ms": 1e3 * (halted[0] - sent),
              "travel_rad": float(np.max(np.abs(halted[1] - first[1]))), "rest_ms": 1e3 * (rested - sent)}
    if command != "stop":
        send_command(session, keys, "abort")
        until(lambda: state_of(session, keys) == "Aborted", "Aborted")
    if state_of(session, keys) == "Aborted":
        send_command(session, keys, "clear")
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=8, help="trials per command (default 8)")
    parser.add_argument("--commands", default="hold,suspend,stop,abort")
    parser.add_argument("--into", type=float, default=0.1, help="seconds into the motion (default 0.1)")
    args = parser.parse_args()
    commands = args.commands.split(",")
    keys = KeySpace("bench")
    device_ep, control_ep = free_loopback_endpoint(), free_loopback_endpoint()
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / "station.toml"
        config.write_text(f'[station]\ncell_id = "bench"\nsimulated = true\n[zenoh]\nconnect = ["{device_ep}"]\n'
                          '[perception]\nmode = "oracle"\n', encoding="utf-8")
        devices = subprocess.Popen([sys.executable, "-m", "cell", "devices", "--sim", "--endpoint", device_ep,
                                    "--cell-id", "bench", "--time-scale", "1"], cwd=REPO,
                                   stdout=subprocess.PIPE, text=True)
        assert devices.stdout is not None
        print(devices.stdout.readline().strip(), flush=True)
        controller = subprocess.Popen([sys.executable, "-m", "cell", "run", "--config", str(config), "--control",
                                       control_ep, "--combo", "top+side", "--pairs", "1000", "--wait-s", "120",
                                       "--no-log"],
                                      cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        session = open_session(loopback_config(connect=[device_ep, control_ep]))
        samples = Samples()
        subscriber = session.declare_subscriber(keys.arm_state, samples)
        results: dict[str, list[dict[str, float]]] = {c: [] for c in commands}
        try:
            for i in range(args.trials):
                for command in commands:
                    results[command].append(trial(session, keys, samples, command, 1 + i % 4, args.into))
        finally:
            subscriber.undeclare()  # type: ignore[no-untyped-call]
            session.close()  # type: ignore[no-untyped-call]
            for process in (controller, devices):
                process.send_signal(signal.SIGTERM)
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
    print(f"{args.trials} trials per command, real time, motions 1-4 of a top+side pair, {args.into} s into it")
    print(f"{'command':<9} {'reply ms':>22} {'halted ms':>22} {'rest ms':>22} {'travel mrad':>22}")
    for command, rows in results.items():
        cells = []
        for key, scale in (("reply_ms", 1.0), ("halted_ms", 1.0), ("rest_ms", 1.0), ("travel_rad", 1e3)):
            v = np.array([r[key] for r in rows]) * scale
            cells.append(f"{np.median(v):6.1f} /{np.percentile(v, 99):6.1f} /{v.max():6.1f}")
        print(f"{command:<9} " + " ".join(f"{c:>22}" for c in cells) + "   (median / p99 / max)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
