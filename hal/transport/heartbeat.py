"""The controller's heartbeat to the arm (``arm/heartbeat``), which the arm's watchdog waits for.

A robot controller stops its arm when the host that commands it goes silent (Universal Robots'
drivers do it with a watchdog the host must keep feeding). Here the controller side
(:class:`HeartbeatSender`, started by :class:`hal.transport.clients.ZenohArm` on connect) puts a
``shoepack.heartbeat/1`` sample on ``arm/heartbeat`` every ``period_s`` seconds of wall time; the arm
server feeds each valid one to the arm (``SimArm.heartbeat()``). If the controller process stalls
or dies, its link drops, or its session closes, the samples stop and an arm with a watchdog makes a
protective stop (outcome ``watchdog``) during its next motion.

Trajectories go to the arm whole, one ``arm/execute`` request per motion, so there is no trajectory
stream to stall: the heartbeat is the one stream the watchdog watches.
"""

from __future__ import annotations

import itertools
import threading
import time
from typing import Any

import zenoh

from hal.messages import MessageError, dumps, parse_payload
from hal.transport.keys import KeySpace
from hal.transport.wire import JSON, log

HEARTBEAT_SCHEMA = "shoepack.heartbeat/1"
DEFAULT_HEARTBEAT_PERIOD_S = 0.05
"""20 Hz: ten beats inside the default 0.5 s watchdog, so a loaded machine's hiccup does not trip it."""


def encode_heartbeat(seq: int, sender: str) -> bytes:
    """``{"schema": "shoepack.heartbeat/1", "seq": n, "sender": "...", "stamp": wall seconds}``."""
    return dumps({"schema": HEARTBEAT_SCHEMA, "seq": seq, "sender": sender, "stamp": time.time()})


def parse_heartbeat(payload: bytes) -> int:
    """The sequence number of a valid heartbeat; MessageError naming the problem otherwise."""
    obj = parse_payload(payload, HEARTBEAT_SCHEMA)
    seq = obj.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise MessageError(f"heartbeat: seq must be a non-negative integer, got {seq!r}")
    if not isinstance(obj.get("sender"), str):
        raise MessageError(f"heartbeat: sender must be a string, got {obj.get('sender')!r}")
    return seq


class HeartbeatSender:
    """Puts a heartbeat on ``keys.arm_heartbeat`` every ``period_s`` (wall time) until ``close()``.

    ``pause()`` / ``resume()`` silence it without closing (what a stalled controller looks like to
    the arm; fault injection and tests use it).
    """

    def __init__(self, session: zenoh.Session, keys: KeySpace, period_s: float = DEFAULT_HEARTBEAT_PERIOD_S,
                 sender: str = "controller") -> None:
        if not period_s > 0:
            raise ValueError(f"heartbeat period_s: expected a positive number of seconds, got {period_s}")
        self.session = session
        self.keys = keys
        self.period_s = float(period_s)
        self.sender = sender
        self.sent = 0
        self._publisher: Any = None
        self._running = threading.Event()
        self._paused = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> HeartbeatSender:
        if self._thread is not None:
            raise RuntimeError("heartbeat sender already started")
        self._publisher = self.session.declare_publisher(
            self.keys.arm_heartbeat, encoding=JSON, congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME, express=True)
        self._running.set()
        self._thread = threading.Thread(target=self._loop, name="arm-heartbeat", daemon=True)
        self._thread.start()
        return self

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def pause(self) -> None:
        self._paused.set()

    def resume(self) -> None:
        self._paused.clear()

    def close(self) -> None:
        """Stop sending and undeclare the publisher (safe twice)."""
        self._running.clear()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(max(1.0, 5 * self.period_s))
        if self._publisher is not None:
            try:
                self._publisher.undeclare()
            except zenoh.ZError as exc:
                log.debug("heartbeat publisher undeclare failed: %s", exc)
            self._publisher = None

    def _loop(self) -> None:
        for seq in itertools.count():
            if not self._running.is_set():
                return
            if not self._paused.is_set():
                try:
                    self._publisher.put(encode_heartbeat(seq, self.sender))
                    self.sent += 1
                except zenoh.ZError as exc:  # the session is closing under us
                    log.debug("heartbeat put failed: %s", exc)
                    return
            time.sleep(self.period_s)
