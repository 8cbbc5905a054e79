"""What the controller publishes for an HMI, on the cell's documented keys (docs/hmi.md).

The operator's page is one more zenoh client, so everything it shows beyond ``cell/state`` travels
on keys of its own, published by :class:`CellTelemetry` (a pair observer) on the controller's
control session:

- ``cell/tree``: ``shoepack.tree_status/1``, the packing tree's nodes in pre-order with their
  status and the running branch, when it changed (cell/tools/tree_status.py: at most every 0.1 s,
  always at the pair's end) and after every skill;
- ``cell/perception``: the camera frame of the last perception as JPEG, with the keypoints, states,
  sides and box drawn, and the ``shoepack.perception_overlay/1`` header as the attachment;
- ``cell/pair``: ``shoepack.pair_progress/1``, the current pair's steps, running leaf and the plan the
  running skill executes (skill, what it expects, robot time);
- ``cell/figures``: ``shoepack.cell_figures/1``, production figures of this run, its failures by
  cause (cell/runtime/causes.py) and its last pairs, from the production log.

Each key also answers a query with its latest sample, so a page opened mid-pair shows the cell at
once. Publishing happens on the pair loop's thread and takes a few ms (a JPEG per perception); the
queryables only hand out bytes already made.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import py_trees
import zenoh
from numpy.typing import NDArray

from cell.runtime.causes import cause_table
from cell.runtime.observers import PairObserver
from cell.runtime.production_log import Outcome, compute_figures
from cell.tools.record import draw_perception
from cell.tools.tree_status import TreeChanges, tree_status
from hal.messages import dumps
from hal.transport.keys import KeySpace
from hal.transport.wire import BYTES, JSON, send_reply

if TYPE_CHECKING:
    from behaviours.world_model import StepRecord
    from cell.runtime.production_log import ProductionLog
    from domain.perceived import Perception
    from hal.messages import RgbdFrame
    from skills.plan import MotionPlan

OVERLAY_SCHEMA = "shoepack.perception_overlay/1"
PAIR_SCHEMA = "shoepack.pair_progress/1"
FIGURES_SCHEMA = "shoepack.cell_figures/1"

LAST_PAIRS = 10
"""How many of the run's last pairs ``cell/figures`` lists."""
JPEG_QUALITY = 80


def _with_robot_times(final: list[dict[str, Any]], heard: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The summary's steps (judged: ``goal``; with hold and resume entries), with the robot time of each
    skill as it was heard ending (the summary does not carry it per step)."""
    times = iter([s for s in heard if "robot_time_s" in s])
    pending = next(times, None)
    steps = []
    for step in final:
        step = dict(step)
        if pending is not None and pending["skill"] == step["skill"]:
            step["robot_time_s"] = pending["robot_time_s"]
            pending = next(times, None)
        steps.append(step)
    return steps


def overlay_header(perception: Perception, shape: tuple[int, ...], seq: int) -> dict[str, Any]:
    """The ``shoepack.perception_overlay/1`` header: what the picture shows, as data."""
    shoes = [{"where": where, "state": str(shoe.state), "side": shoe.visible_side}
             for where, group in (("table", perception.shoes), ("box", perception.shoes_in_box)) for shoe in group]
    return {"schema": OVERLAY_SCHEMA, "format": "jpeg", "width": int(shape[1]), "height": int(shape[0]),
            "shoes": shoes, "box": perception.box is not None, "problems": list(perception.problems),
            "notes": list(perception.notes), "seq": seq, "stamp": time.time()}


class CellTelemetry(PairObserver):
    """Publishes the tree, the perception overlay, the pair's progress and the figures (see module docstring).

    ``log`` is the run's production log (None: ``--no-log``, and ``cell/figures`` says so); the figures
    cover the pairs started since ``since`` (epoch s; default: when this object was made, the run's start). ``close()`` undeclares everything (before the
    session closes).
    """

    def __init__(self, session: zenoh.Session, keys: KeySpace, log: ProductionLog | None = None, *,
                 since: float | None = None) -> None:
        self.keys = keys
        self.log = log
        self._since = time.time() if since is None else since
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[bytes, bytes | None]] = {}
        self._publishers = {key: session.declare_publisher(key, encoding=BYTES if key == keys.cell_perception
                                                           else JSON)
                            for key in (keys.cell_tree, keys.cell_perception, keys.cell_pair, keys.cell_figures)}
        self._queryables: list[Any] = [session.declare_queryable(key, self._answerer(key)) for key in self._publishers]
        self._tree = TreeChanges()
        self._frames = 0
        self._pair: dict[str, Any] = {"schema": PAIR_SCHEMA, "index": None, "steps": [], "running": None,
                                      "ended": False}
        self._publish_figures()

    # ------------------------------------------------------------------------------ events

    def start_pair(self, index: int) -> object:
        self._pair = {"schema": PAIR_SCHEMA, "index": index, "steps": [], "running": None, "ended": False}
        self._publish_pair()
        return None

    def frame(self, frame: RgbdFrame, perception: Perception, world_T_camera: NDArray[np.float64]) -> object:
        image = draw_perception(frame, perception, world_T_camera)
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY,
                                                                                 JPEG_QUALITY])
        if not ok:
            raise ValueError("the camera frame could not be encoded as JPEG")
        self._frames += 1
        header = overlay_header(perception, image.shape, self._frames)
        self._put(self.keys.cell_perception, jpeg.tobytes(), dumps(header))
        return None

    def tick(self, root: py_trees.behaviour.Behaviour) -> object:
        tip = root.tip()
        running = None if tip is None else tip.name
        if running != self._pair["running"]:
            self._pair["running"] = running
            self._publish_pair()
        if self._tree.due(root):
            self._publish_tree(root)
        return None

    def plan(self, plan: MotionPlan) -> object:
        self._pair["planned"] = {k: v for k, v in plan.to_json().items() if k != "steps"} | {
            "motions": len(plan.motions)}
        self._publish_pair()
        return None

    def step(self, record: StepRecord) -> object:
        self._pair["steps"].append({**record.to_json(), "robot_time_s": round(record.robot_time_s, 3)})
        self._publish_pair()
        return None

    def tree(self, root: py_trees.behaviour.Behaviour, label: str) -> object:
        self._tree.sent(root)
        self._publish_tree(root)
        return None

    def summary(self, summary: dict[str, Any]) -> object:
        self._pair.update(ended=True, running=None, success=bool(summary["success"]), failure=summary.get("failure"),
                          combo=summary.get("combo"), seed=summary.get("seed"),
                          robot_time_s=summary.get("robot_time_s"))
        self._pair["steps"] = _with_robot_times(summary.get("steps", []), self._pair["steps"])
        self._publish_pair()
        self._publish_figures()
        return None

    def close(self) -> None:
        for queryable in self._queryables:
            queryable.undeclare()
        for publisher in self._publishers.values():
            publisher.undeclare()  # type: ignore[no-untyped-call]
        self._queryables.clear()
        self._publishers.clear()

    # ------------------------------------------------------------------------------ publishing

    def _publish_tree(self, root: py_trees.behaviour.Behaviour) -> None:
        self._put(self.keys.cell_tree, dumps(tree_status(root)))

    def _publish_pair(self) -> None:
        self._put(self.keys.cell_pair, dumps({**self._pair, "stamp": time.time()}))

    def _publish_figures(self) -> None:
        self._put(self.keys.cell_figures, dumps(self.figures()))

    def figures(self) -> dict[str, Any]:
        """The ``shoepack.cell_figures/1`` object: this run's figures and last pairs (from the production log)."""
        if self.log is None:
            return {"schema": FIGURES_SCHEMA, "logged": False, "since": self._since, "figures": None,
                    "last_pairs": []}
        cycles = self.log.cycles(since=self._since)

        last = [{"id": c.id, "started_at": c.started_at, "combo": c.initial_combo, "shoe": c.shoe_type,
                 "outcome": None if c.outcome is None else str(c.outcome), "failure": c.failure_reason,
                 "robot_time_s": round(c.robot_time_s, 2), "retries": c.retries} for c in cycles[-LAST_PAIRS:]]
        ended = [{"success": c.outcome is Outcome.SUCCESS, "failure": c.failure_reason, "shoe": c.shoe_type,
                  "combo": c.initial_combo, "seed": c.seed} for c in cycles if c.outcome is not None]
        return {"schema": FIGURES_SCHEMA, "logged": True, "since": self._since,
                "figures": compute_figures(cycles, self._since), "failures_by_cause": cause_table(ended),
                "last_pairs": last[::-1]}

    def _put(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        with self._lock:
            self._latest[key] = (payload, attachment)
            publisher = self._publishers.get(key)
        if publisher is not None:
            publisher.put(payload, attachment=attachment)

    def _answerer(self, key: str) -> Callable[[zenoh.Query], None]:
        """The queryable of ``key``: its latest sample, named by ``key`` (a line view's query is a wildcard)."""
        encoding = BYTES if key == self.keys.cell_perception else JSON

        def answer(query: zenoh.Query) -> None:
            with self._lock:
                latest = self._latest.get(key)
            if latest is not None:
                send_reply(query, latest[0], encoding=encoding, attachment=latest[1], key=key)
        return answer
