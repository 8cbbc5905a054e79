"""What a controlled `cell run` publishes for the HMI: the tree's live status, the perception overlay, the pair's
steps and the production figures, each on its documented key, and each answered as a query for a late page.

The controller runs in this process (``--in-process`` devices, on a thread) with ``--control`` on a loopback
endpoint; this test is the HMI's zenoh client on that endpoint, plays the operator (reset, start, then stop)
and checks what arrived against the pair's own summary and the production log.
"""

from __future__ import annotations

import json
import threading
from collections import defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import zenoh

from cell.cli import main
from cell.runtime.control import CellControlError, read_state, send_command
from cell.runtime.production_log import ProductionLog
from cell.tools.tree_status import tree_status
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from tests.waiting import wait_until

pytestmark = pytest.mark.slow

KEYS = KeySpace("cell0")
PAIR_GUARD_S = 120.0


class Heard:
    """Every sample of the cell's HMI keys, by kind (``tree``, ``perception``, ...), as they arrive."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.samples: dict[str, list[tuple[bytes, bytes | None]]] = defaultdict(list)

    def __call__(self, sample: zenoh.Sample) -> None:
        kind = str(sample.key_expr).rsplit("/", 1)[-1]
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self.lock:
            self.samples[kind].append((sample.payload.to_bytes(), attachment))

    def json(self, kind: str) -> list[dict[str, Any]]:
        with self.lock:
            return [json.loads(p) for p, _ in self.samples[kind]]


def test_a_controlled_run_publishes_what_the_hmi_shows(tmp_path: Path) -> None:
    endpoint, log_path = free_loopback_endpoint(), tmp_path / "production.sqlite3"
    codes: list[int] = []
    controller = threading.Thread(target=lambda: codes.append(main([
        "run", "--in-process", "--control", endpoint, "--seed", "2", "--perception", "oracle", "--log",
        str(log_path), "--exit-on-stop", "--wait-s", "120"])), daemon=True)
    controller.start()
    session = open_session(loopback_config(connect=[endpoint]))
    heard = Heard()
    subscriber = session.declare_subscriber(f"{KEYS.prefix}/cell/*", heard)
    try:
        wait_until(lambda: _state(session) == "Stopped", "the controller serving", timeout=PAIR_GUARD_S)
        assert send_command(session, KEYS, "reset")["ok"]
        wait_until(lambda: _state(session) == "Idle", "Idle", timeout=PAIR_GUARD_S)
        assert send_command(session, KEYS, "start")["ok"]
        wait_until(lambda: any(p["ended"] for p in heard.json("pair")), "the pair ending", timeout=PAIR_GUARD_S)
        wait_until(lambda: any(f["figures"]["cycles"] == 1 for f in heard.json("figures")), "figures after the pair")

        pair = next(p for p in heard.json("pair") if p["ended"])
        assert pair["success"] is True and pair["combo"] == "side+bottom"
        growing = [len(p["steps"]) for p in heard.json("pair") if not p["ended"] and p["index"] == pair["index"]]
        assert max(growing) == len([s for s in pair["steps"]]) and 0 in growing  # one sample per step as it ended
        assert all(s["robot_time_s"] > 0 for s in pair["steps"] if s["skill"] != "home")
        running = {p["running"] for p in heard.json("pair") if p["running"]}
        assert {"Push", "Place first"} & running, running

        trees = heard.json("tree")
        assert any(n["status"] == "RUNNING" and n["on_branch"] for t in trees for n in t["nodes"])
        final = trees[-1]
        assert final["nodes"][0]["parent"] is None and all(n["parent"] < i for i, n in enumerate(final["nodes"])
                                                            if i)
        assert final["status"] == "SUCCESS"

        with heard.lock:
            jpeg, attachment = heard.samples["perception"][-1]
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        header = json.loads(attachment or b"{}")
        assert image.shape[:2] == (header["height"], header["width"]) == (480, 640)
        assert header["schema"] == "shoepack.perception_overlay/1" and header["box"] is True
        assert [s["where"] for s in header["shoes"]] == ["box", "box"]  # the last perception: the pair packed

        figures = heard.json("figures")[-1]
        with ProductionLog(log_path, create=False) as log:
            (cycle,) = log.cycles()
        assert figures["last_pairs"][0]["id"] == cycle.id and figures["figures"]["pairs_packed"] == 1

        for kind in ("tree", "pair", "figures", "perception"):  # a page opened now is shown the latest at once
            (reply,) = list(session.get(f"shoepack/*/cell/{kind}", timeout=5.0))
            assert reply.ok is not None and str(reply.ok.key_expr) == f"{KEYS.prefix}/cell/{kind}"
            with heard.lock:
                assert reply.ok.payload.to_bytes() == heard.samples[kind][-1][0]

        assert send_command(session, KEYS, "stop")["ok"]
        controller.join(timeout=60)
        assert not controller.is_alive() and codes == [0]
    finally:
        subscriber.undeclare()
        if controller.is_alive():
            try:
                send_command(session, KEYS, "stop")
            except CellControlError:
                pass
            controller.join(timeout=60)
        session.close()


def _state(session: zenoh.Session) -> str | None:
    try:
        return str(read_state(session, KEYS, timeout=1.0)["state"])
    except CellControlError:
        return None


def test_tree_status_lists_the_running_branch_from_the_root_to_the_tip() -> None:
    import py_trees

    running = py_trees.behaviours.Running(name="Moving")
    root = py_trees.composites.Sequence("Pack", memory=True, children=[
        py_trees.behaviours.Success(name="Perceive"),
        py_trees.composites.Selector("Choose", memory=False, children=[py_trees.behaviours.Failure(name="No"),
                                                                        running]),
        py_trees.behaviours.Success(name="Later")])
    root.tick_once()
    status = tree_status(root)
    by_name = {n["name"]: n for n in status["nodes"]}
    assert status["tip"] == "Moving" and status["status"] == "RUNNING"
    assert [n["name"] for n in status["nodes"] if n["on_branch"]] == ["Pack", "Choose", "Moving"]
    assert by_name["No"]["status"] == "FAILURE" and by_name["Later"]["status"] == "INVALID"
    assert by_name["Choose"]["kind"] == "selector" and by_name["Moving"]["depth"] == 2
    assert by_name["Moving"]["parent"] == status["nodes"].index(by_name["Choose"])


def test_figures_count_this_runs_pairs_by_cause_from_the_production_log(tmp_path: Path) -> None:
    from cell.tools.telemetry import CellTelemetry

    session = open_session(loopback_config())
    try:
        ticks = iter(float(t) for t in range(1000, 2000, 10))
        with ProductionLog(tmp_path / "production.sqlite3", clock=lambda: next(ticks)) as log:
            earlier = log.begin_cycle(shoe_type="sports", box="sports", initial_combo="top+top", seed=1)
            log.end_cycle(earlier, outcome="failure", failure_reason="the pair took longer than 600 s")
            telemetry = CellTelemetry(session, KEYS, log, since=1015.0)  # the run starts after `earlier` ended
            for seed, reason in ((2, None), (3, "perception failed 3 times in a row: found 1 shoe (1 with a pose "
                                              "on the table, 0 in the box), expected 2")):
                cycle = log.begin_cycle(shoe_type="sports", box="sports", initial_combo="side+bottom", seed=seed)
                log.end_cycle(cycle, outcome="failure" if reason else "success", failure_reason=reason,
                              robot_time_s=15.0)
            figures = telemetry.figures()
            telemetry.close()
    finally:
        session.close()
    assert figures["figures"]["cycles"] == 2 and figures["figures"]["pairs_packed"] == 1
    assert [(c["cause"], c["pairs"]) for c in figures["failures_by_cause"]] == [("detection", 1)]
    assert [p["outcome"] for p in figures["last_pairs"]] == ["failure", "success"]  # newest first


def test_a_tree_is_sent_when_it_changed_never_held_back_at_its_end() -> None:
    import py_trees

    from cell.tools.tree_status import TreeChanges

    leaf = py_trees.behaviours.StatusQueue(name="Moving", queue=[py_trees.common.Status.RUNNING] * 3,
                                           eventually=py_trees.common.Status.SUCCESS)
    root = py_trees.composites.Sequence("Pack", memory=True, children=[leaf])
    every_change, throttled = TreeChanges(period_s=0.0), TreeChanges(period_s=1e9)
    root.tick_once()
    assert every_change.due(root) and throttled.due(root)  # the first status is a change
    root.tick_once()
    assert not every_change.due(root) and not throttled.due(root)  # nothing changed
    throttled.sent(root)
    for _ in range(3):
        root.tick_once()
    assert root.status is py_trees.common.Status.SUCCESS
    assert throttled.due(root)  # the tree ended: sent although the period has not passed
    assert every_change.due(root) and not every_change.due(root)
