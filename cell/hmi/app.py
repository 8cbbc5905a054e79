"""The HMI's web application (FastAPI): the operator's page, the line view, a JSON API and a live event stream.

Pages: ``/cell/<id>`` (one cell: PackML state and the commands valid now, what to do next, the
camera frame with the perception drawn, the tree's live status, the pair's steps, production
figures), ``/line`` (every cell seen), ``/`` (the default cell). API:

- ``GET /api/state?cell=ID``: ``{"state": <PackML state>, "mode", "allowed_commands", "guidance", ...}``
  (the controller's ``shoepack.cell_state/1``); 404 when no such cell was heard;
- ``POST /api/command`` with ``{"command": "reset"|"start"|..., "cell": ID?}``: 200 with the new state
  when taken; 400 for a malformed body or an unknown command, 409 when the controller refuses it (the
  reason: not valid in this state), 401 without the operator token where one is required, 429 when
  commands come faster than an operator presses buttons, 503 when no controller answers. A refused
  command changes nothing; every request and its outcome is kept in ``GET /api/actions``;
- ``GET /api/tree``, ``/api/pair``, ``/api/figures``, ``/api/frame`` (header), ``/api/frame.jpg``,
  ``/api/cells``, ``/api/info``; ``GET /api/events?cell=ID`` (server-sent events: ``state``, ``tree``,
  ``pair``, ``figures``, ``perception``; ``cell=*``: ``cells`` for the line view).
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Header, HTTPException, Query, Request
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from sse_starlette.sse import EventSourceResponse

from cell.hmi.feed import KINDS, CellControlError, CellFeed, CellView
from cell.runtime.packml import Command
from hal.transport.keys import KeySpace

log = logging.getLogger(__name__)

STATIC = Path(__file__).with_name("static")
COMMANDS = tuple(c.value for c in Command)
ACTIONS_KEPT = 200
"""How many operator requests ``/api/actions`` keeps (newest first)."""
LINE_PERIOD_S = 1.0
"""How often the line view's event stream sends the list of cells."""


@dataclass
class CommandRate:
    """A token bucket: ``burst`` commands at once, then ``per_s`` a second; a person presses far fewer."""

    burst: float = 5.0
    per_s: float = 2.0

    def __post_init__(self) -> None:
        if not (self.burst >= 1 and self.per_s > 0):
            raise ValueError(f"command rate: burst >= 1 and per_s > 0, got {self.burst}, {self.per_s}")
        self._tokens = self.burst
        self._at = time.monotonic()
        self._lock = threading.Lock()

    def take(self) -> bool:
        with self._lock:
            now = time.monotonic()
            self._tokens = min(self.burst, self._tokens + (now - self._at) * self.per_s)
            self._at = now
            if self._tokens < 1:
                return False
            self._tokens -= 1
            return True


def create_app(feed: CellFeed, *, default_cell: str = "cell0", token: str | None = None,
               rate: CommandRate | None = None) -> FastAPI:
    """The HMI over ``feed``. ``token``: the operator token every command must carry
    (``Authorization: Bearer <token>``); None: commands need none (loopback only, see cell.commands.hmi)."""
    KeySpace(default_cell)
    rate = rate or CommandRate()
    actions: deque[dict[str, Any]] = deque(maxlen=ACTIONS_KEPT)
    actions_lock = threading.Lock()
    app = FastAPI(title="shoepack HMI", docs_url="/api/docs", redoc_url=None)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    def view(cell: str) -> CellView:
        try:
            KeySpace(cell)
        except ValueError as exc:
            raise HTTPException(400, f"cell: {exc}") from exc
        found = feed.cell(cell)
        if found is None:
            raise HTTPException(404, f"no cell {cell!r} heard on this HMI's session yet (is its controller "
                                     "running with --control or --router, and reachable?)")
        return found

    def latest(cell: str, kind: str) -> dict[str, Any]:
        value = getattr(view(cell), kind)
        if value is None:
            raise HTTPException(404, f"cell {cell!r} has published no cell/{kind} yet")
        return dict(value)

    def note(cell: str, command: object, status: int, outcome: str) -> None:
        entry = {"time": time.time(), "cell": cell, "command": command, "status": status, "outcome": outcome}
        with actions_lock:
            actions.appendleft(entry)
        log.info("hmi command %r to %s: %d %s", command, cell, status, outcome)

    # ------------------------------------------------------------------------------ pages

    @app.get("/", include_in_schema=False)
    def home() -> RedirectResponse:
        return RedirectResponse(f"/cell/{default_cell}")

    @app.get("/cell/{cell_id}", include_in_schema=False)
    def cell_page(cell_id: str) -> FileResponse:
        return FileResponse(STATIC / "cell.html", media_type="text/html")

    @app.get("/line", include_in_schema=False)
    def line_page() -> FileResponse:
        return FileResponse(STATIC / "line.html", media_type="text/html")

    # ------------------------------------------------------------------------------ reading

    @app.get("/api/info")
    def info() -> dict[str, Any]:
        return {"default_cell": default_cell, "token_required": token is not None, "commands": list(COMMANDS)}

    @app.get("/api/cells")
    def cells() -> list[dict[str, Any]]:
        return feed.cells()

    def reader(kind: str) -> Callable[[str], dict[str, Any]]:
        def read(cell: str = Query(default_cell)) -> dict[str, Any]:
            return latest(cell, kind)
        return read

    for path, kind in (("/api/state", "state"), ("/api/tree", "tree"), ("/api/pair", "pair"),
                       ("/api/figures", "figures"), ("/api/frame", "frame_header")):
        app.add_api_route(path, reader(kind), methods=["GET"], name=kind)

    @app.get("/api/frame.jpg")
    def frame(cell: str = Query(default_cell)) -> Response:
        jpeg = view(cell).frame
        if jpeg is None:
            raise HTTPException(404, f"cell {cell!r} has published no camera frame yet")
        return Response(jpeg, media_type="image/jpeg", headers={"Cache-Control": "no-store"})

    @app.get("/api/actions")
    def operator_actions(cell: str | None = None) -> list[dict[str, Any]]:
        with actions_lock:
            return [a for a in actions if cell is None or a["cell"] == cell]

    # ------------------------------------------------------------------------------ commanding

    @app.post("/api/command")
    async def command(request: Request, authorization: str | None = Header(default=None)) -> JSONResponse:
        if token is not None and not _bearer_matches(authorization, token):
            note(default_cell, None, 401, "no or wrong operator token")
            raise HTTPException(401, "this HMI needs the operator token for commands (Authorization: Bearer ...)")
        body = await request.body()
        try:
            obj = json.loads(body)
        except (json.JSONDecodeError, UnicodeDecodeError):
            note(default_cell, None, 400, "body is not JSON")
            raise HTTPException(400, 'the body must be JSON: {"command": "start"}') from None
        if not isinstance(obj, dict) or not isinstance(obj.get("command"), str):
            note(default_cell, None, 400, "no command")
            raise HTTPException(400, 'the body must be a JSON object with a "command" text, e.g. {"command": "start"}')
        name, cell = obj["command"].strip().lower(), obj.get("cell", default_cell)
        if not isinstance(cell, str):
            raise HTTPException(400, '"cell": expected a cell id (text)')
        view(cell)  # 400 or 404 before anything is sent
        if name not in COMMANDS:
            note(cell, name, 400, "unknown command")
            raise HTTPException(400, f"unknown command {name!r}; the commands are {', '.join(COMMANDS)}")
        if not rate.take():
            note(cell, name, 429, "too many commands")
            raise HTTPException(429, f"too many commands: at most {rate.burst:g} at once and {rate.per_s:g} a "
                                     "second; this one was not sent")
        try:
            reply = await asyncio.to_thread(feed.command, cell, name)
        except CellControlError as exc:
            note(cell, name, 503, str(exc))
            raise HTTPException(503, f"the cell's controller did not answer: {exc}") from exc
        if not reply.get("ok"):
            reason = str(reply.get("error") or "refused")
            note(cell, name, 409, reason)
            raise HTTPException(409, f"{name} refused: {reason}")
        note(cell, name, 200, f"taken; the cell is {reply.get('state')}")
        return JSONResponse({"ok": True, "command": name, "cell": cell, "state": reply.get("state")})

    # ------------------------------------------------------------------------------ live

    @app.get("/api/events")
    async def events(request: Request, cell: str = Query(default_cell)) -> EventSourceResponse:
        if cell == "*":
            return EventSourceResponse(_line_events(feed, request), ping=10)
        try:
            KeySpace(cell)
        except ValueError as exc:
            raise HTTPException(400, f"cell: {exc}") from exc
        return EventSourceResponse(_cell_events(feed, cell, request), ping=10)

    return app


def _bearer_matches(header: str | None, token: str) -> bool:
    if header is None or not header.startswith("Bearer "):
        return False
    return hmac.compare_digest(header.removeprefix("Bearer ").strip().encode(), token.encode())


def _payload(view: CellView, kind: str) -> dict[str, Any] | None:
    if kind == "perception":
        return None if view.frame_header is None else {**view.frame_header, "seq": view.seq["perception"]}
    value = getattr(view, kind)
    return None if value is None else dict(value)


async def _cell_events(feed: CellFeed, cell: str, request: Request) -> AsyncIterator[dict[str, str]]:
    """Every kind once (what the cell shows now), then each change; changes that pile up are coalesced."""
    loop = asyncio.get_running_loop()
    changed: asyncio.Queue[str] = asyncio.Queue()

    def listener(cell_id: str, kind: str, seq: int) -> None:
        if cell_id == cell:
            try:
                loop.call_soon_threadsafe(changed.put_nowait, kind)
            except RuntimeError:  # the loop closed (server shutting down)
                pass

    feed.add_listener(listener)
    try:
        pending = set(KINDS)
        while not await request.is_disconnected():
            view = feed.cell(cell)
            for kind in sorted(pending):
                data = None if view is None else _payload(view, kind)
                if data is not None:
                    yield {"event": kind, "data": json.dumps(data)}
            try:
                pending = {await asyncio.wait_for(changed.get(), timeout=1.0)}
            except TimeoutError:
                pending = set()
            while not changed.empty():
                pending.add(changed.get_nowait())
    finally:
        feed.remove_listener(listener)


async def _line_events(feed: CellFeed, request: Request) -> AsyncIterator[dict[str, str]]:
    while not await request.is_disconnected():
        yield {"event": "cells", "data": json.dumps(feed.cells())}
        await asyncio.sleep(LINE_PERIOD_S)
