"""What the HMI knows of the cells it sees: the latest of each cell's keys, kept from zenoh samples.

The HMI is one more zenoh client. :class:`CellFeed` subscribes to ``shoepack/*/cell/*`` (one cell,
or every cell of a line behind a router), keeps per cell the latest ``cell/state``, ``cell/tree``,
``cell/pair``, ``cell/figures`` and ``cell/perception`` (JPEG and header), and asks for them once at
start (a controller answers each with its latest), so a page opened mid-pair shows the cell at once.
Every change is handed to the listeners (the page's event streams) as ``(cell_id, kind, seq)``.
Commands go to one cell's ``cell/command`` (never a wildcard) and come back as the controller's reply.

Zenoh callbacks only store and notify; nothing here blocks them.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from cell.runtime.control import CellControlError, send_command
from hal.transport.keys import EVERY_CELL, KeySpace, cell_id_of

log = logging.getLogger(__name__)

KINDS = ("state", "tree", "pair", "figures", "perception")
"""The ``cell/<kind>`` keys the HMI shows."""
INITIAL_QUERY_S = 2.0
"""How long the start-up query for each kind waits for the cells' answers."""

Listener = Callable[[str, str, int], None]
"""Called with ``(cell_id, kind, seq)`` after each change (on a zenoh thread: must return at once)."""


@dataclass
class CellView:
    """The latest of one cell's keys; ``heard`` is when anything last arrived (monotonic s)."""

    cell_id: str
    state: dict[str, Any] | None = None
    tree: dict[str, Any] | None = None
    pair: dict[str, Any] | None = None
    figures: dict[str, Any] | None = None
    frame: bytes | None = None
    frame_header: dict[str, Any] | None = None
    heard: float = 0.0
    seq: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))

    def summary(self, now: float) -> dict[str, Any]:
        """One row of the line view: state, what to do next, how long since the cell was heard, figures."""
        state = self.state or {}
        figures = (self.figures or {}).get("figures") or {}
        logged = None if self.figures is None else bool(self.figures.get("logged"))
        return {"logged": logged, "cell_id": self.cell_id, "state": state.get("state"), "mode": state.get("mode"),
                "step": state.get("step"), "guidance": state.get("guidance"),
                "last_fault": state.get("last_fault"), "heard_s_ago": round(now - self.heard, 1),
                "pairs_packed": figures.get("pairs_packed"), "cycles": figures.get("cycles"),
                "success_rate": figures.get("success_rate"), "pairs_per_hour": figures.get("pairs_per_hour")}


class CellFeed:
    """The cells seen on ``session`` (see module docstring); ``start()``, then ``close()`` before the session."""

    def __init__(self, session: zenoh.Session, *, command_timeout_s: float = 5.0) -> None:
        self.session = session
        self.command_timeout_s = command_timeout_s
        self._cells: dict[str, CellView] = {}
        self._lock = threading.Lock()
        self._listeners: list[Listener] = []
        self._subscriber: Any = None

    def start(self) -> CellFeed:
        self._subscriber = self.session.declare_subscriber(f"{EVERY_CELL}/cell/*", self._on_sample)
        threading.Thread(target=self._ask_everyone, name="hmi-initial-query", daemon=True).start()
        return self

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None

    # ------------------------------------------------------------------------------ reading

    def add_listener(self, listener: Listener) -> None:
        with self._lock:
            self._listeners.append(listener)

    def remove_listener(self, listener: Listener) -> None:
        with self._lock:
            if listener in self._listeners:
                self._listeners.remove(listener)

    def cell(self, cell_id: str) -> CellView | None:
        with self._lock:
            return self._cells.get(cell_id)

    def cells(self) -> list[dict[str, Any]]:
        """Every cell heard, by id, as line-view rows."""
        now = time.monotonic()
        with self._lock:
            return [self._cells[c].summary(now) for c in sorted(self._cells)]

    def refresh(self, cell_id: str | None = None) -> None:
        """Ask the controllers (one cell, or all) for their latest of every kind, and wait for the answers."""
        prefix = EVERY_CELL if cell_id is None else KeySpace(cell_id).prefix
        for kind in KINDS:
            try:
                for reply in self.session.get(f"{prefix}/cell/{kind}", timeout=INITIAL_QUERY_S):
                    if reply.ok is not None:
                        self._on_sample(reply.ok)
            except zenoh.ZError as exc:
                log.warning("hmi: asking for cell/%s failed: %s", kind, exc)

    # ------------------------------------------------------------------------------ commanding

    def command(self, cell_id: str, command: str) -> dict[str, Any]:
        """Send ``command`` to one cell's controller; its reply (``ok`` true or false with ``error``).

        Raises CellControlError when no controller answers (the page says the cell is not reachable).
        """
        return send_command(self.session, KeySpace(cell_id), command, timeout=self.command_timeout_s)

    # ------------------------------------------------------------------------------ samples

    def _ask_everyone(self) -> None:
        try:
            self.refresh()
        except Exception:  # the session closed under the thread at shutdown
            log.debug("hmi: initial query ended", exc_info=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        cell_id, kind = cell_id_of(key), key.rsplit("/", 1)[-1]
        if cell_id is None or kind not in KINDS:
            return
        try:
            if kind == "perception":
                header = _json(sample.attachment.to_bytes() if sample.attachment is not None else b"")
                update: dict[str, Any] = {"frame": sample.payload.to_bytes(), "frame_header": header}
            else:
                update = {kind: _json(sample.payload.to_bytes())}
        except ValueError as exc:
            log.warning("hmi: %s: %s (sample ignored)", key, exc)
            return
        with self._lock:
            view = self._cells.setdefault(cell_id, CellView(cell_id))
            for name, value in update.items():
                setattr(view, name, value)
            view.heard = time.monotonic()
            view.seq[kind] += 1
            seq = view.seq[kind]
            listeners = list(self._listeners)
        for listener in listeners:
            listener(cell_id, kind, seq)


def _json(payload: bytes) -> dict[str, Any]:
    try:
        obj = json.loads(payload)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"not JSON: {exc}") from exc
    if not isinstance(obj, dict):
        raise ValueError("not a JSON object")
    return obj


__all__ = ["KINDS", "CellControlError", "CellFeed", "CellView"]
