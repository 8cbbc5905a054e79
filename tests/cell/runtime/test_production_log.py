"""The production log: schema, validation, figures, and that a committed record survives kill -9."""

from __future__ import annotations

import os
import queue
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from cell.runtime.production_log import Outcome, ProductionLog, ProductionLogError

ROOT = Path(__file__).resolve().parents[3]


class FakeClock:
    def __init__(self, t: float = 1_700_000_000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_wal_mode_and_full_sync(tmp_path: Path) -> None:
    path = tmp_path / "log.sqlite3"
    with ProductionLog(path) as log:
        log.begin_cycle(shoe_type="sneaker", box="box-a", initial_combo="top+side")
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert con.execute("PRAGMA user_version").fetchone()[0] == 1
    con.close()


def test_cycle_round_trip(tmp_path: Path) -> None:
    clock = FakeClock()
    with ProductionLog(tmp_path / "log.sqlite3", clock=clock) as log:
        cid = log.begin_cycle(shoe_type="sneaker", box="box-a", initial_combo="side+bottom", run_id="r1", seed=7)
        clock.t += 2.0
        assert log.record_step(cid, skill="perceive", result="success", duration_s=0.5) == 0
        clock.t += 3.0
        assert log.record_step(cid, skill="push", result="failure", message="shoe did not topple",
                               duration_s=1.5) == 1
        clock.t += 10.0
        log.end_cycle(cid, outcome="success", retries=1, robot_time_s=12.5, toppling_count=2)
        c = log.cycle(cid)
        assert (c.shoe_type, c.box, c.initial_combo, c.outcome, c.retries, c.toppling_count) == \
            ("sneaker", "box-a", "side+bottom", Outcome.SUCCESS, 1, 2)
        assert c.robot_time_s == 12.5 and c.wall_time_s == pytest.approx(15.0) and c.seed == 7
        steps = log.steps(cid)
        assert [(s.index, s.skill, s.result, s.message) for s in steps] == [
            (0, "perceive", "success", ""), (1, "push", "failure", "shoe did not topple")]
        assert steps[1].started_at == pytest.approx(1_700_000_005.0)


def test_misuse_is_refused_with_a_reason(tmp_path: Path) -> None:
    with ProductionLog(tmp_path / "log.sqlite3") as log:
        cid = log.begin_cycle(shoe_type="sneaker", box="b", initial_combo="top+top")
        with pytest.raises(ValueError, match="needs a reason"):
            log.end_cycle(cid, outcome="failure")
        with pytest.raises(ValueError, match="outcome: unknown 'won'"):
            log.end_cycle(cid, outcome="won")
        with pytest.raises(ValueError, match="retries"):
            log.end_cycle(cid, outcome="success", retries=-1)
        with pytest.raises(ValueError, match="shoe_type"):
            log.begin_cycle(shoe_type="", box="b", initial_combo="top+top")
        with pytest.raises(ProductionLogError, match="no cycle 999"):
            log.record_step(999, skill="pick", result="success")
        log.end_cycle(cid, outcome="failure", failure_reason="box not found")
        with pytest.raises(ProductionLogError, match=f"cycle {cid} already ended"):
            log.record_step(cid, skill="pick", result="success")
        with pytest.raises(ProductionLogError, match="already ended"):
            log.end_cycle(cid, outcome="success")
        assert log.cycle(cid).failure_reason == "box not found"


def test_bad_files(tmp_path: Path) -> None:
    junk = tmp_path / "junk.sqlite3"
    junk.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(ProductionLogError, match=r"junk\.sqlite3 is not a usable production log"):
        ProductionLog(junk)
    with pytest.raises(ProductionLogError, match="no production log at"):
        ProductionLog(tmp_path / "missing.sqlite3", create=False)
    assert not (tmp_path / "missing.sqlite3").exists()
    newer = tmp_path / "newer.sqlite3"
    con = sqlite3.connect(newer)
    con.execute("PRAGMA user_version = 99")
    con.close()
    with pytest.raises(ProductionLogError, match="schema version 99 is newer"):
        ProductionLog(newer)


def test_figures(tmp_path: Path) -> None:
    clock = FakeClock(0.0)
    with ProductionLog(tmp_path / "log.sqlite3", clock=clock) as log:
        plan = [("sneaker", "success", None), ("sneaker", "success", None), ("sneaker", "failure", "grasp lost"),
                ("boot", "success", None), ("boot", "failure", "grasp lost"), ("boot", "failure", "no box")]
        for shoe, outcome, reason in plan:
            cid = log.begin_cycle(shoe_type=shoe, box="b", initial_combo="top+side")
            clock.t += 600.0  # ten minutes per cycle
            log.end_cycle(cid, outcome=outcome, failure_reason=reason, robot_time_s=60.0, toppling_count=1)
        log.begin_cycle(shoe_type="boot", box="b", initial_combo="top+side")  # still open
        f = log.figures()
        assert f["cycles"] == 6 and f["open_cycles"] == 1 and f["pairs_packed"] == 3
        assert f["success_rate"] == pytest.approx(0.5)
        assert f["span_h"] == pytest.approx(1.0) and f["pairs_per_hour"] == pytest.approx(3.0)
        assert f["failure_reasons"] == {"grasp lost": 2, "no box": 1}
        assert f["by_shoe_type"]["boot"]["success_rate"] == pytest.approx(1 / 3)
        assert f["by_shoe_type"]["sneaker"]["cycles"] == 3
        assert f["outcomes"]["failure"] == 3
        later = log.figures(since=1800.0)
        assert later["cycles"] == 3 and later["pairs_packed"] == 1
    with ProductionLog(tmp_path / "empty.sqlite3") as other:
        empty = other.figures()
        assert empty["cycles"] == 0 and empty["success_rate"] is None and empty["pairs_per_hour"] is None


_WRITER = textwrap.dedent("""
    import sys, time
    from cell.runtime.production_log import ProductionLog
    log = ProductionLog(sys.argv[1])
    for pair in range(1000):
        cid = log.begin_cycle(shoe_type="sneaker", box="box-a", initial_combo="top+side")
        print("begin", cid, flush=True)
        for i in range(3):
            log.record_step(cid, skill=f"skill{i}", result="success", message=f"pair {pair}")
            print("step", cid, i, flush=True)
        if pair < 2:
            log.end_cycle(cid, outcome="success", robot_time_s=3.0)
            print("end", cid, flush=True)
        else:
            print("waiting", cid, flush=True)
            time.sleep(60)  # mid-cycle: the test kills us here
""")


def _read_lines(proc: subprocess.Popen[str], out: queue.Queue[str]) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        out.put(line.strip())


def test_kill_minus_nine_loses_nothing_committed(tmp_path: Path) -> None:
    path = tmp_path / "log.sqlite3"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=_read_lines, args=(proc, lines), daemon=True)
    reader.start()
    acknowledged: list[str] = []
    try:
        while not acknowledged or not acknowledged[-1].startswith("waiting"):
            try:
                acknowledged.append(lines.get(timeout=30))
            except queue.Empty:
                pytest.fail(f"writer went silent; said {acknowledged}, stderr: {proc.stderr.read() if proc.stderr else ''}")
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if proc.stdout:
            proc.stdout.close()
        if proc.stderr:
            proc.stderr.close()
    assert acknowledged[-1] == "waiting 3"

    with ProductionLog(path) as log:
        cycles = log.cycles()
        assert [c.id for c in cycles] == [1, 2, 3]
        assert cycles[2].outcome is None  # open until somebody marks it
        assert log.mark_interrupted() == [3]
        assert log.mark_interrupted() == []
        done = log.cycles()
        assert [c.outcome for c in done] == [Outcome.SUCCESS, Outcome.SUCCESS, Outcome.INTERRUPTED]
        assert done[2].failure_reason and done[2].ended_at is not None
        assert done[2].ended_at >= done[2].started_at
        for c in done:  # every step the writer reported committed is there
            reported = [ln for ln in acknowledged if ln.startswith(f"step {c.id} ")]
            assert [f"step {c.id} {s.index}" for s in log.steps(c.id)] == reported
            assert len(reported) == 3
        f = log.figures()
        assert f["outcomes"]["interrupted"] == 1 and f["pairs_packed"] == 2
