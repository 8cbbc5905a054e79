"""The cell's PackML state machine on zenoh: ``cell/command`` (queryable) and ``cell/state`` (published).

Operators (``cell command hold``, an HMI) send ``{"schema": "shoepack.cell_command/1", "command":
"hold"}`` as a query on ``shoepack/<cell_id>/cell/command``; the reply says ``ok`` with the new state,
or ``ok: false`` with an ``error`` that names the problem (a command not valid now, an unknown
command, a malformed payload) and nothing changes. ``cell/state`` carries ``shoepack.cell_state/1``:
the state, the current step, the last fault and the commands valid now, published on every change
and at least every ``period_s``; a query on ``cell/state`` returns the same object (late joiners).

Zenoh callbacks only enqueue; one worker thread handles commands and publishes, so command replies
and state samples leave in the order the state changed. The runtime (``cell run``) owns the session
and the machine; this server only connects them.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Self

import zenoh

from cell.runtime.guidance import UNIT_MODE, operator_guidance
from cell.runtime.packml import TRANSITIONS, CellStateMachine, Command, Fault, Result, State, Transition
from hal.messages import MessageError, dumps, ok_reply, parse_payload
from hal.transport.keys import KeySpace
from hal.transport.wire import JSON, log, query_payload, refusal, send_reply

COMMAND_SCHEMA = "shoepack.cell_command/1"
ORDER_SCHEMA = "shoepack.cell_order/1"
STATE_SCHEMA = "shoepack.cell_state/1"

DEFAULT_CONTROL_ENDPOINT = "tcp/127.0.0.1:7448"
"""Where a controller listens for operator sessions (``cell command``) unless its station config says
otherwise; the devices keep hal.transport.config.DEFAULT_ENDPOINT."""

DEFAULT_STATE_PERIOD_S = 1.0
_POLL_S = 0.05  # how often the worker looks for a step change the machine does not announce


def encode_command(command: Command | str) -> bytes:
    """The ``cell/command`` payload for a command name."""
    return dumps({"schema": COMMAND_SCHEMA, "command": str(command)})


def encode_order(tree: str) -> bytes:
    """The ``cell/order`` payload naming the next order's tree (a name of trees/data or a file path)."""
    return dumps({"schema": ORDER_SCHEMA, "tree": tree})


def decode_order(payload: bytes) -> str:
    """The tree a ``cell/order`` payload names; MessageError names what is wrong."""
    return _text_field(payload, ORDER_SCHEMA, "tree", "a tree name or file path")


def decode_command(payload: bytes) -> str:
    """The command name in a ``cell/command`` payload; MessageError names what is wrong."""
    return _text_field(payload, COMMAND_SCHEMA, "command", "a command name")


def _text_field(payload: bytes, schema: str, name: str, what: str) -> str:
    value = parse_payload(payload, schema).get(name)
    if not isinstance(value, str) or not value.strip():
        raise MessageError(f"{name}: expected {what} (text), got {value!r:.80}")
    return value


def state_message(state: State, step: str | None, fault: Fault | None, cell_id: str,
                  seq: int = 0) -> dict[str, Any]:
    """The ``shoepack.cell_state/1`` object (``stamp``: wall-clock seconds of publication; ``guidance``:
    what the operator must do next, in words)."""
    return {"schema": STATE_SCHEMA, "cell_id": cell_id, "state": str(state), "mode": UNIT_MODE, "step": step,
            "guidance": operator_guidance(state, fault),
            "last_fault": None if fault is None else fault.to_json(),
            "allowed_commands": [str(c) for c in Command if state in TRANSITIONS[c]],
            "may_tick_tree": state is State.EXECUTE, "seq": seq, "stamp": time.time()}


@dataclass(frozen=True)
class _Request:
    """A query for the worker, with the key of the queryable that took it."""

    key: str
    query: zenoh.Query


class CellControlServer:
    """Serves ``cell/command`` and publishes ``cell/state`` for one machine; ``start()``, then ``close()``.

    ``on_command(command, result)`` is called on the worker thread after each applied or refused
    command (for the runtime's log); it must not block. ``on_order(tree)`` (optional) serves
    ``cell/order``: it returns what it took (a sentence) or raises ValueError with why it refused.
    """

    def __init__(self, session: zenoh.Session, machine: CellStateMachine, keys: KeySpace, *,
                 period_s: float = DEFAULT_STATE_PERIOD_S,
                 on_command: Callable[[str, Result], None] | None = None,
                 on_order: Callable[[str], str] | None = None) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s: expected a positive number of seconds, got {period_s!r}")
        self.session = session
        self.machine = machine
        self.keys = keys
        self.period_s = float(period_s)
        self._on_command = on_command
        self._on_order = on_order
        self._queue: queue.SimpleQueue[_Request | Transition | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name=f"cell-control-{keys.cell_id}", daemon=True)
        self._declared: list[Any] = []
        self._publisher: zenoh.Publisher | None = None
        self._seq = 0
        self._started = False
        self._closed = False

    def start(self) -> Self:
        """Declare the publisher and queryables, publish the current state, start the worker."""
        if self._started:
            raise RuntimeError("cell control server already started")
        if self._closed:
            raise RuntimeError("cell control server was closed; make a new one")
        self._started = True
        self._publisher = self.session.declare_publisher(self.keys.cell_state, encoding=JSON)
        for key in (self.keys.cell_command, self.keys.cell_state) + ((self.keys.cell_order,) if self._on_order else ()):
            self._declared.append(self.session.declare_queryable(key, self._enqueue(key)))
        self.machine.add_observer(self._queue.put)
        self._thread.start()
        self._queue.put(None)  # first publication, from the worker
        return self

    def close(self) -> None:
        """Stop serving and publishing; undeclares everything (call before closing the session; safe twice)."""
        if self._closed or not self._started:
            self._closed = True
            return
        self._closed = True
        self.machine.remove_observer(self._queue.put)
        for entity in self._declared:
            entity.undeclare()
        self._declared.clear()
        self._queue.put(None)
        self._thread.join(timeout=5.0)
        if self._publisher is not None:
            self._publisher.undeclare()  # type: ignore[no-untyped-call]
            self._publisher = None

    def __enter__(self) -> Self:
        return self.start()

    def _enqueue(self, key: str) -> Callable[[zenoh.Query], None]:
        """A queryable's callback: the query, tagged with the key it was declared on, goes to the worker.

        The tag, not the query's key, says what was asked: a line view's ``shoepack/*/cell/state`` is a
        wildcard that reaches this cell's state queryable and must not be read as a command.
        """
        return lambda query: self._queue.put(_Request(key, query))

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------- worker

    def _loop(self) -> None:
        last_sent: tuple[Any, ...] | None = None
        last_time = 0.0
        while not self._closed or not self._queue.empty():
            try:
                item = self._queue.get(timeout=_POLL_S)
            except queue.Empty:
                item = None
            try:
                if isinstance(item, _Request):
                    self._answer(item.key, item.query)
                current = self.machine.snapshot()
                now = time.monotonic()
                # every transition is published (even A -> B -> A between two polls), so is a step change
                if isinstance(item, Transition) or current != last_sent or now - last_time >= self.period_s:
                    self._publish(item if isinstance(item, Transition) else None)
                    last_sent, last_time = current, now
            except Exception:
                log.exception("cell control: handling %r failed", item)
                if isinstance(item, _Request):
                    send_reply(item.query, refusal("internal controller error; see the controller's log"),
                               key=item.key)

    def _publish(self, transition: Transition | None) -> None:
        if self._publisher is None or self._closed:
            return
        self._seq += 1
        state, step, fault = self.machine.snapshot()
        if transition is not None:  # the state this sample announces, not a later one
            state, step, fault = transition.state, transition.step, transition.last_fault
        msg = state_message(state, step, fault, self.keys.cell_id, self._seq)
        if transition is not None:
            msg["previous"] = str(transition.previous)
            msg["cause"] = transition.cause
        self._publisher.put(dumps(msg), encoding=JSON)

    def _answer(self, key: str, query: zenoh.Query) -> None:
        if key == self.keys.cell_state:
            send_reply(query, dumps(state_message(*self.machine.snapshot(), self.keys.cell_id, self._seq)), key=key)
            return
        if str(query.key_expr) != key:  # a wildcard: "start" to shoepack/*/cell/command would start a whole line
            send_reply(query, refusal(f"{query.key_expr}: a command or order must name one cell ({key}), not a "
                                      "wildcard", state=str(self.machine.state)), key=key)
            return
        if key == self.keys.cell_order and self._on_order is not None:
            try:
                tree = decode_order(query_payload(query))
                taken = self._on_order(tree)
            except ValueError as exc:  # MessageError, a tree file's problems, a state that takes no order
                send_reply(query, refusal(f"cell/order refused: {exc}", state=str(self.machine.state)))
                return
            send_reply(query, ok_reply(tree=tree, taken=taken, state=str(self.machine.state)))
            return
        try:
            name = decode_command(query_payload(query))
        except MessageError as exc:
            send_reply(query, refusal(f"{key}: {exc}", state=str(self.machine.state)))
            return
        result = self.machine.command(name)
        if self._on_command is not None:
            self._on_command(name, result)
        if result.ok:
            send_reply(query, ok_reply(command=name.strip().lower(), state=str(result.state)))
        else:
            send_reply(query, refusal(result.reason, command=name, state=str(result.state)))


class CellControlError(Exception):
    """No controller answered, or its answer was not a valid reply."""


def send_command(session: zenoh.Session, keys: KeySpace, command: str, timeout: float = 2.0) -> dict[str, Any]:
    """Send one command to the cell's controller and return its reply (``ok`` true or false).

    Raises CellControlError when no controller answers within ``timeout`` or the reply is not JSON.
    """
    return _query(session, keys.cell_command, encode_command(command), timeout)


def send_order(session: zenoh.Session, keys: KeySpace, tree: str, timeout: float = 5.0) -> dict[str, Any]:
    """Ask the controller to run the next order with ``tree``; its reply (``ok`` true or false)."""
    return _query(session, keys.cell_order, encode_order(tree), timeout)


def read_state(session: zenoh.Session, keys: KeySpace, timeout: float = 2.0) -> dict[str, Any]:
    """The controller's current ``shoepack.cell_state/1`` (by query, not by waiting for a sample)."""
    return _query(session, keys.cell_state, None, timeout)


def _query(session: zenoh.Session, key: str, payload: bytes | None, timeout: float) -> dict[str, Any]:
    if not timeout > 0:
        raise ValueError(f"timeout: expected a positive number of seconds, got {timeout!r}")
    replies = session.get(key, payload=payload, encoding=JSON, timeout=timeout)
    for reply in replies:  # the channel ends when the query is finalised (all replied, or timeout)
        if reply.ok is None:
            text = reply.err.payload.to_string() if reply.err is not None else "unknown error"
            raise CellControlError(f"{key}: zenoh error reply: {text}")
        try:
            obj = json.loads(reply.ok.payload.to_bytes())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise CellControlError(f"{key}: reply is not JSON: {exc}") from exc
        if not isinstance(obj, dict):
            raise CellControlError(f"{key}: reply is not a JSON object")
        return obj
    raise CellControlError(f"{key}: no cell controller answered within {timeout:.1f} s "
                           "(is `cell run` running for this cell id, and reachable at this endpoint?)")
