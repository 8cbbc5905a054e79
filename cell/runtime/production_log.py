"""The production log: every pair (cycle) and each of its steps in SQLite, durable on every commit.

Operators trust an unattended station by its record, so a row that was committed is never lost: the
database runs in WAL mode with ``synchronous=FULL``, and every call here is one transaction that is
committed before the call returns. If the controller dies mid-cycle (kill -9, power cut), the cycle
stays open; the next controller calls :meth:`ProductionLog.mark_interrupted` on start-up and the cycle
is then marked ``interrupted`` with its steps kept.

One controller writes a log; any number of readers (``cell log``) may read it at the same time.
Times are wall-clock seconds since the epoch (UTC), durations are seconds.

Tables (schema version 1, ``PRAGMA user_version``):

- ``cycles``: ``id``, ``started_at``, ``ended_at`` (NULL while open), ``shoe_type``, ``box``,
  ``initial_combo``, ``outcome`` (NULL while open; see :class:`Outcome`), ``failure_reason``,
  ``retries``, ``robot_time_s``, ``toppling_count``, ``run_id``, ``seed``.
- ``steps``: ``id``, ``cycle_id``, ``idx`` (0, 1, ... within the cycle), ``skill``, ``result``,
  ``message``, ``started_at``, ``duration_s``.
"""

from __future__ import annotations

import os
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from types import TracebackType
from typing import Any, Self

SCHEMA_VERSION = 1

LOG_PATH_ENV = "SHOEPACK_PRODUCTION_LOG"


def default_log_path() -> Path:
    """Where the controller writes and ``cell log`` reads unless told otherwise.

    ``$SHOEPACK_PRODUCTION_LOG`` if set, else ``$XDG_STATE_HOME/shoepack/production.sqlite3``
    (``~/.local/state/shoepack/production.sqlite3`` when XDG_STATE_HOME is unset).
    """
    explicit = os.environ.get(LOG_PATH_ENV)
    if explicit:
        return Path(explicit)
    state_home = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(state_home) / "shoepack" / "production.sqlite3"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS cycles (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at     REAL    NOT NULL,
    ended_at       REAL,
    shoe_type      TEXT    NOT NULL,
    box            TEXT    NOT NULL,
    initial_combo  TEXT    NOT NULL,
    outcome        TEXT,
    failure_reason TEXT,
    retries        INTEGER NOT NULL DEFAULT 0,
    robot_time_s   REAL    NOT NULL DEFAULT 0,
    toppling_count INTEGER NOT NULL DEFAULT 0,
    run_id         TEXT,
    seed           INTEGER
);
CREATE INDEX IF NOT EXISTS cycles_started ON cycles(started_at);
CREATE TABLE IF NOT EXISTS steps (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    cycle_id    INTEGER NOT NULL REFERENCES cycles(id),
    idx         INTEGER NOT NULL,
    skill       TEXT    NOT NULL,
    result      TEXT    NOT NULL,
    message     TEXT    NOT NULL DEFAULT '',
    started_at  REAL    NOT NULL,
    duration_s  REAL    NOT NULL DEFAULT 0,
    UNIQUE (cycle_id, idx)
);
"""


class ProductionLogError(Exception):
    """The log file cannot be used (not a database, newer schema, missing) or a call misuses it."""


class Outcome(StrEnum):
    """How a cycle ended."""

    SUCCESS = "success"  # the pair is in the box in the standard pose
    FAILURE = "failure"  # the tree gave up on the pair; failure_reason says why
    STOPPED = "stopped"  # an operator stop or hold ended the cycle before the pair was done
    ABORTED = "aborted"  # an emergency stop / abort ended the cycle
    INTERRUPTED = "interrupted"  # the controller died mid-cycle; set by mark_interrupted()


@dataclass(frozen=True)
class StepRecord:
    """One step of a cycle: which skill ran, its result and message, when and for how long."""

    cycle_id: int
    index: int
    skill: str
    result: str
    message: str
    started_at: float
    duration_s: float


@dataclass(frozen=True)
class CycleRecord:
    """One pair as logged; ``ended_at`` and ``outcome`` are None while the cycle is open."""

    id: int
    started_at: float
    ended_at: float | None
    shoe_type: str
    box: str
    initial_combo: str
    outcome: Outcome | None
    failure_reason: str | None
    retries: int
    robot_time_s: float
    toppling_count: int
    run_id: str | None
    seed: int | None

    @property
    def wall_time_s(self) -> float | None:
        return None if self.ended_at is None else self.ended_at - self.started_at


class ProductionLog:
    """A production log file; create or open with ``ProductionLog(path)``, close with :meth:`close`.

    ``create=False`` refuses a path that does not exist (what a reader wants); ``clock`` gives the
    wall-clock time used for stamps not passed explicitly.
    """

    def __init__(self, path: str | Path, *, create: bool = True, clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self._clock = clock
        self._lock = threading.Lock()
        if not create and not self.path.is_file():
            raise ProductionLogError(f"no production log at {self.path}")
        if create:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._conn = sqlite3.connect(str(self.path), isolation_level=None, check_same_thread=False,
                                         timeout=10.0)
        except sqlite3.Error as exc:
            raise ProductionLogError(f"cannot open production log {self.path}: {exc}") from exc
        try:
            self._prepare()
        except sqlite3.DatabaseError as exc:
            self._conn.close()
            raise ProductionLogError(f"{self.path} is not a usable production log: {exc}") from exc
        except ProductionLogError:
            self._conn.close()
            raise

    def _prepare(self) -> None:
        c = self._conn
        c.execute("PRAGMA busy_timeout = 10000")
        mode = c.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if str(mode).lower() != "wal":
            raise ProductionLogError(f"{self.path}: could not switch to WAL journal mode (got {mode!r})")
        c.execute("PRAGMA synchronous = FULL")
        c.execute("PRAGMA foreign_keys = ON")
        version = int(c.execute("PRAGMA user_version").fetchone()[0])
        if version > SCHEMA_VERSION:
            raise ProductionLogError(
                f"{self.path}: schema version {version} is newer than this controller's {SCHEMA_VERSION}")
        if version < SCHEMA_VERSION:
            with self._transaction():
                c.executescript("BEGIN IMMEDIATE;" + _SCHEMA + f"PRAGMA user_version = {SCHEMA_VERSION};")

    # ----------------------------------------------------------------------------- lifecycle

    def close(self) -> None:
        """Close the file; safe to call twice."""
        with self._lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None  # type: ignore[assignment]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """One committed transaction under the lock; BEGIN is issued by the caller's first statement."""
        with self._lock:
            if self._conn is None:
                raise ProductionLogError(f"production log {self.path} is closed")
            try:
                yield self._conn
                if self._conn.in_transaction:
                    self._conn.execute("COMMIT")
            except BaseException:
                if self._conn.in_transaction:
                    self._conn.execute("ROLLBACK")
                raise

    # -------------------------------------------------------------------------------- writes

    def begin_cycle(self, *, shoe_type: str, box: str, initial_combo: str, run_id: str | None = None,
                    seed: int | None = None, started_at: float | None = None) -> int:
        """Open a cycle (one pair) and return its id; committed before returning."""
        for name, value in (("shoe_type", shoe_type), ("box", box), ("initial_combo", initial_combo)):
            _require_text(name, value)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise ValueError(f"seed: expected an integer or None, got {seed!r}")
        stamp = self._clock() if started_at is None else float(started_at)
        with self._transaction() as c:
            c.execute("BEGIN IMMEDIATE")
            cur = c.execute(
                "INSERT INTO cycles (started_at, shoe_type, box, initial_combo, run_id, seed) "
                "VALUES (?, ?, ?, ?, ?, ?)", (stamp, shoe_type, box, initial_combo, run_id, seed))
            cycle_id = cur.lastrowid
        assert cycle_id is not None
        return int(cycle_id)

    def record_step(self, cycle_id: int, *, skill: str, result: str, message: str = "",
                    duration_s: float = 0.0, started_at: float | None = None) -> int:
        """Append a step to an open cycle and return its index within the cycle (0, 1, ...)."""
        _require_text("skill", skill)
        _require_text("result", result)
        if not isinstance(message, str):
            raise ValueError(f"message: expected text, got {type(message).__name__}")
        duration = _non_negative("duration_s", duration_s)
        stamp = self._clock() if started_at is None else float(started_at)
        with self._transaction() as c:
            c.execute("BEGIN IMMEDIATE")
            self._require_open(c, cycle_id)
            idx = int(c.execute("SELECT COUNT(*) FROM steps WHERE cycle_id = ?", (cycle_id,)).fetchone()[0])
            c.execute("INSERT INTO steps (cycle_id, idx, skill, result, message, started_at, duration_s) "
                      "VALUES (?, ?, ?, ?, ?, ?, ?)", (cycle_id, idx, skill, result, message, stamp, duration))
        return idx

    def end_cycle(self, cycle_id: int, *, outcome: Outcome | str, failure_reason: str | None = None,
                  retries: int = 0, robot_time_s: float = 0.0, toppling_count: int = 0,
                  ended_at: float | None = None) -> None:
        """Close an open cycle with its outcome and figures; a non-success outcome needs a reason."""
        try:
            out = Outcome(outcome)
        except ValueError as exc:
            raise ValueError(f"outcome: unknown {outcome!r}; valid: {', '.join(o.value for o in Outcome)}") \
                from exc
        if out is not Outcome.SUCCESS and (not isinstance(failure_reason, str) or not failure_reason.strip()):
            raise ValueError(f"failure_reason: a cycle that ended {out.value!r} needs a reason")
        if out is Outcome.SUCCESS and failure_reason is not None:
            raise ValueError("failure_reason: a successful cycle has no failure reason")
        n_retries = _count("retries", retries)
        n_topples = _count("toppling_count", toppling_count)
        robot = _non_negative("robot_time_s", robot_time_s)
        stamp = self._clock() if ended_at is None else float(ended_at)
        with self._transaction() as c:
            c.execute("BEGIN IMMEDIATE")
            self._require_open(c, cycle_id)
            c.execute("UPDATE cycles SET ended_at = ?, outcome = ?, failure_reason = ?, retries = ?, "
                      "robot_time_s = ?, toppling_count = ? WHERE id = ?",
                      (stamp, out.value, failure_reason, n_retries, robot, n_topples, cycle_id))

    def mark_interrupted(self, reason: str = "controller stopped before the cycle ended") -> list[int]:
        """Mark every open cycle ``interrupted`` (call once at start-up); returns their ids.

        The end time is the end of the cycle's last logged step, or its own start if it has none: the
        last moment the log knows the controller was alive.
        """
        _require_text("reason", reason)
        with self._transaction() as c:
            c.execute("BEGIN IMMEDIATE")
            ids = [int(r[0]) for r in c.execute("SELECT id FROM cycles WHERE ended_at IS NULL ORDER BY id")]
            for cid in ids:
                last = c.execute("SELECT MAX(started_at + duration_s) FROM steps WHERE cycle_id = ?",
                                 (cid,)).fetchone()[0]
                c.execute("UPDATE cycles SET ended_at = COALESCE(?, started_at), outcome = ?, "
                          "failure_reason = ? WHERE id = ?", (last, Outcome.INTERRUPTED.value, reason, cid))
        return ids

    @staticmethod
    def _require_open(c: sqlite3.Connection, cycle_id: int) -> None:
        if isinstance(cycle_id, bool) or not isinstance(cycle_id, int):
            raise ValueError(f"cycle_id: expected an integer, got {cycle_id!r}")
        row = c.execute("SELECT outcome FROM cycles WHERE id = ?", (cycle_id,)).fetchone()
        if row is None:
            raise ProductionLogError(f"no cycle {cycle_id} in the production log")
        if row[0] is not None:
            raise ProductionLogError(f"cycle {cycle_id} already ended ({row[0]})")

    # --------------------------------------------------------------------------------- reads

    def cycle(self, cycle_id: int) -> CycleRecord:
        with self._transaction() as c:
            row = c.execute(f"SELECT {_CYCLE_COLUMNS} FROM cycles WHERE id = ?", (cycle_id,)).fetchone()
        if row is None:
            raise ProductionLogError(f"no cycle {cycle_id} in the production log")
        return _cycle(row)

    def cycles(self, since: float | None = None) -> list[CycleRecord]:
        """All cycles started at or after ``since`` (all when None), oldest first."""
        with self._transaction() as c:
            rows = c.execute(f"SELECT {_CYCLE_COLUMNS} FROM cycles WHERE started_at >= ? ORDER BY id",
                             (float("-inf") if since is None else float(since),)).fetchall()
        return [_cycle(r) for r in rows]

    def steps(self, cycle_id: int) -> list[StepRecord]:
        with self._transaction() as c:
            rows = c.execute("SELECT cycle_id, idx, skill, result, message, started_at, duration_s FROM steps "
                             "WHERE cycle_id = ? ORDER BY idx", (cycle_id,)).fetchall()
        return [StepRecord(int(r[0]), int(r[1]), r[2], r[3], r[4], float(r[5]), float(r[6])) for r in rows]

    def figures(self, since: float | None = None) -> dict[str, Any]:
        """Production figures over the cycles started at or after ``since`` (all when None).

        ``pairs_per_hour`` is successful pairs per hour of production span (first start to last end of
        the ended cycles); ``success_rate`` is successes over ended cycles (interrupted ones count as
        not successful); open cycles are only counted in ``open_cycles``.
        """
        return compute_figures(self.cycles(since), since)


_CYCLE_COLUMNS = ("id, started_at, ended_at, shoe_type, box, initial_combo, outcome, failure_reason, retries, "
                  "robot_time_s, toppling_count, run_id, seed")


def _cycle(r: tuple[Any, ...]) -> CycleRecord:
    return CycleRecord(int(r[0]), float(r[1]), None if r[2] is None else float(r[2]), r[3], r[4], r[5],
                       None if r[6] is None else Outcome(r[6]), r[7], int(r[8]), float(r[9]), int(r[10]),
                       r[11], None if r[12] is None else int(r[12]))


def compute_figures(cycles: list[CycleRecord], since: float | None = None) -> dict[str, Any]:
    """The figures of :meth:`ProductionLog.figures` from a list of cycles (pure, for testing and reuse)."""
    ended = [c for c in cycles if c.outcome is not None]
    ok = [c for c in ended if c.outcome is Outcome.SUCCESS]
    span_h = 0.0
    if ended:
        span_h = (max(c.ended_at or c.started_at for c in ended) - min(c.started_at for c in ended)) / 3600.0
    reasons: dict[str, int] = {}
    for c in ended:
        if c.outcome is not Outcome.SUCCESS:
            key = c.failure_reason or str(c.outcome)
            reasons[key] = reasons.get(key, 0) + 1
    by_shoe: dict[str, dict[str, Any]] = {}
    for shoe in sorted({c.shoe_type for c in ended}):
        group = [c for c in ended if c.shoe_type == shoe]
        wins = sum(1 for c in group if c.outcome is Outcome.SUCCESS)
        by_shoe[shoe] = {"cycles": len(group), "success": wins, "success_rate": wins / len(group),
                         "mean_robot_time_s": _mean([c.robot_time_s for c in group
                                                     if c.outcome is Outcome.SUCCESS]),
                         "mean_toppling_count": _mean([float(c.toppling_count) for c in group])}
    outcomes = {o.value: sum(1 for c in ended if c.outcome is o) for o in Outcome}
    return {
        "since": since,
        "cycles": len(ended),
        "open_cycles": len(cycles) - len(ended),
        "pairs_packed": len(ok),
        "success_rate": (len(ok) / len(ended)) if ended else None,
        "pairs_per_hour": (len(ok) / span_h) if span_h > 0 else None,
        "cycles_per_hour": (len(ended) / span_h) if span_h > 0 else None,
        "span_h": span_h,
        "outcomes": outcomes,
        "mean_robot_time_s": _mean([c.robot_time_s for c in ok]),
        "mean_wall_time_s": _mean([c.wall_time_s or 0.0 for c in ok]),
        "mean_retries": _mean([float(c.retries) for c in ended]),
        "mean_toppling_count": _mean([float(c.toppling_count) for c in ended]),
        "failure_reasons": dict(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))),
        "by_shoe_type": by_shoe,
    }


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _require_text(name: str, value: object) -> None:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{name}: expected a non-empty text, got {value!r}")


def _count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name}: expected a non-negative integer, got {value!r}")
    return value


def _non_negative(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 or value == float("inf"):
        raise ValueError(f"{name}: expected a finite non-negative number, got {value!r}")
    return float(value)
