"""Sim-only control of a simulated cell over zenoh: reset the world per pair, read its ground truth.

A real station has no such keys. A simulated one (``cell devices --sim`` or the embedded default of
``cell run``) serves, next to the arm, gripper and camera:

- ``shoepack/<cell>/sim/reset`` (queryable): ``{"schema": "shoepack.sim_reset/1", "combo": C, "seed": N}``
  puts a fresh pair on the table in combination C (``domain.scene.COMBINATIONS``); reply
  ``shoepack.reply/1`` with ``world`` (the dump below) or ``ok: false`` naming the problem.
- ``shoepack/<cell>/sim/world`` (queryable, no payload): reply with ``world`` = ``CellWorld.dump()``
  (box, shoes, checks of eqs. 6-9), ``snapshot`` (the full scene for ground-truth perception, see
  :func:`snapshot_to_json`), ``shoe``, ``box``, ``combos`` (those the shoe type can start in),
  ``events`` (grasps, releases and contacts since the reset).
- liveliness token ``shoepack/<cell>/alive/sim``.

:class:`SimulatedCell` is the simulated side (world + devices + these servers), used by both
``cell devices --sim`` and ``cell run``'s embedded station; :class:`SimWorldClient` is the
controller's side.
"""

from __future__ import annotations

import json
import math
from typing import Any, Self

import numpy as np
import zenoh

from domain.catalogue.loader import load_box, load_shoe
from domain.scene import (
    COMBINATIONS,
    BoxPlacement,
    Handedness,
    SceneSnapshot,
    ShoeInScene,
    ShoePose,
    ShoeSize,
    ShoeState,
    VisibleSide,
)
from hal.interfaces import DeviceError
from hal.messages import MessageError, parse_payload
from hal.sim.station import SimStation
from hal.sim.world import CellWorld
from hal.transport.clients import DEFAULT_TIMEOUT, ZenohDevice
from hal.transport.keys import KeySpace
from hal.transport.servers import StationServers
from hal.transport.serving import Worker, query_worker
from hal.transport.wire import log, query_payload, refusal, send_reply

SIM = "sim"
RESET_SCHEMA = "shoepack.sim_reset/1"
SNAPSHOT_SCHEMA = "shoepack.scene_snapshot/1"


def reset_key(keys: KeySpace) -> str:
    return f"{keys.prefix}/sim/reset"


def world_key(keys: KeySpace) -> str:
    return f"{keys.prefix}/sim/world"


def possible_combos(world: CellWorld) -> list[str]:
    """The combinations the world's shoe type can start in (no bottom state: no *bottom combos)."""
    model = world.shoe_model
    return [c for c in COMBINATIONS if all(model.has_state(s.split("-")[0]) for s in c.split("+"))]


# ------------------------------------------------------------------------------------ snapshots


def snapshot_to_json(snapshot: SceneSnapshot) -> dict[str, Any]:
    """A lossless JSON form of a scene snapshot (full rotations and sizes), for remote ground truth."""
    return {"schema": SNAPSHOT_SCHEMA, "table_z": snapshot.table_z, "box_type": snapshot.box_type,
            "box": {"center": list(snapshot.box.center), "yaw": snapshot.box.yaw, "size": list(snapshot.box.size),
                    "wall": snapshot.box.wall},
            "shoes": [{"name": s.name, "handedness": str(s.handedness), "type": s.shoe_type,
                       "size": [s.size.length, s.size.width, s.size.height],
                       "position": list(s.pose.position), "rotation": [list(r) for r in s.pose.rotation],
                       "state": str(s.state), "visible_side": None if s.visible_side is None else str(s.visible_side),
                       "in_box": s.in_box, "held": s.held} for s in snapshot.shoes],
            "stamp": snapshot.stamp}


def snapshot_from_json(obj: dict[str, Any]) -> SceneSnapshot:
    """Inverse of :func:`snapshot_to_json`; raises ValueError naming the first bad field."""
    if obj.get("schema") != SNAPSHOT_SCHEMA:
        raise ValueError(f"snapshot: expected schema {SNAPSHOT_SCHEMA!r}, got {obj.get('schema')!r}")
    try:
        b = obj["box"]
        box = BoxPlacement(tuple(float(v) for v in b["center"]), float(b["yaw"]),  # type: ignore[arg-type]
                           tuple(float(v) for v in b["size"]), float(b["wall"]))  # type: ignore[arg-type]
        shoes = []
        for s in obj["shoes"]:
            rotation = np.array(s["rotation"], dtype=float)
            if rotation.shape != (3, 3):
                raise ValueError(f"shoe {s.get('name')!r}: rotation must be 3x3")
            shoes.append(ShoeInScene(
                name=str(s["name"]), handedness=Handedness(s["handedness"]), shoe_type=str(s["type"]),
                size=ShoeSize(*(float(v) for v in s["size"])),
                pose=ShoePose.from_matrix(np.array(s["position"], dtype=float), rotation),
                state=ShoeState(s["state"]),
                visible_side=None if s["visible_side"] is None else VisibleSide(s["visible_side"]),
                in_box=bool(s["in_box"]), held=bool(s["held"])))
        return SceneSnapshot(float(obj["table_z"]), box, str(obj["box_type"]), tuple(shoes), float(obj["stamp"]))
    except (KeyError, TypeError) as exc:
        raise ValueError(f"snapshot: missing or mistyped field: {exc}") from exc


# ------------------------------------------------------------------------------------ server side


class SimWorldServer:
    """Serves ``sim/reset`` and ``sim/world`` of one world; ``close()`` before the session (safe twice).

    ``world_lock`` must be the lock the simulated devices take around the world (the station's
    ``LockedHooks``), so a reset never interleaves with a motion, a grasp or a render.
    """

    def __init__(self, session: zenoh.Session, world: CellWorld, keys: KeySpace, world_lock: Any) -> None:
        self.session = session
        self.world = world
        self.keys = keys
        self.lock = world_lock
        self._worker: Worker[zenoh.Query] = query_worker(f"{keys.prefix}/sim", self._on_query)
        self._declared: list[Any] = []
        self._token: Any = None

    def start(self) -> Self:
        self._worker.start()
        for key in (reset_key(self.keys), world_key(self.keys)):
            self._declared.append(self.session.declare_queryable(key, self._worker.enqueue))
        self._token = self.session.liveliness().declare_token(self.keys.alive(SIM))
        return self

    def close(self) -> None:
        for entity in ([self._token] if self._token is not None else []) + self._declared:
            try:
                entity.undeclare()
            except zenoh.ZError as exc:
                log.debug("undeclare failed: %s", exc)
        self._token = None
        self._declared.clear()
        self._worker.close()

    def _on_query(self, query: zenoh.Query) -> None:
        if str(query.key_expr) == reset_key(self.keys):
            send_reply(query, self._reset(query_payload(query)))
        else:
            send_reply(query, self._reply(world=self.world.dump(), snapshot=snapshot_to_json(self.world.snapshot()),
                                          shoe=self.world.shoe_model.name, box=self.world.box_model.name,
                                          combos=possible_combos(self.world), events=list(self.world.events)))

    def _reset(self, raw: bytes) -> bytes:
        try:
            request = parse_payload(raw, RESET_SCHEMA)
        except MessageError as exc:
            return refusal(f"sim/reset: {exc}")
        combo, seed = request.get("combo"), request.get("seed")
        if not isinstance(seed, int) or isinstance(seed, bool):
            return refusal(f"sim/reset: seed must be an integer, got {seed!r}")
        if combo not in possible_combos(self.world):
            return refusal(f"sim/reset: combination {combo!r} is not possible for shoe type "
                           f"{self.world.shoe_model.name!r} (possible: {', '.join(possible_combos(self.world))})")
        with self.lock:
            try:
                self.world.reset(combo, seed=seed)
            except (ValueError, RuntimeError) as exc:
                return refusal(f"sim/reset: {exc}")
            dump = self.world.dump()
        return self._reply(world=dump)

    @staticmethod
    def _reply(**fields: Any) -> bytes:
        return json.dumps({"schema": "shoepack.reply/1", "ok": True, **fields}).encode()


class SimulatedCell:
    """The simulated side of a cell: a CellWorld, the simulated devices on it, and their servers.

    ``serve(session, keys)`` puts the arm, gripper, camera and the sim control keys on a session;
    the returned handle's ``close()`` stops them (before the session closes).
    """

    def __init__(self, shoe: str, box: str, seed: int = 0, time_scale: float = math.inf,
                 state_rate_hz: float = 500.0) -> None:
        self.world = CellWorld(load_shoe(shoe), load_box(box), seed=seed)
        self.station = SimStation(hooks=self.world, time_scale=time_scale, state_rate_hz=state_rate_hz)

    def serve(self, session: zenoh.Session, keys: KeySpace) -> StationServers:
        devices = self.station.serve(session, keys)
        try:
            sim = SimWorldServer(session, self.world, keys, self.station.hooks._lock).start()
        except Exception:
            devices.close()
            raise
        return StationServers([*devices.servers, sim])  # type: ignore[list-item]

    def close(self) -> None:
        self.station.close()


# ------------------------------------------------------------------------------------ client side


class SimWorldClient(ZenohDevice):
    """The controller's handle on a simulated cell's world: reset per pair, ground truth after it."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, timeout: float = DEFAULT_TIMEOUT) -> None:
        super().__init__(session, keys, SIM, timeout)
        self._info: dict[str, Any] | None = None

    def _world(self) -> dict[str, Any]:
        self._require_connected()
        return self._call(world_key(self.keys), None)

    def reset(self, combo: str, seed: int) -> dict[str, Any]:
        """Put a fresh pair in ``combo`` on the table; returns the world dump. Refusals raise CommandRefusedError."""
        self._require_connected()
        payload = json.dumps({"schema": RESET_SCHEMA, "combo": combo, "seed": int(seed)}).encode()
        fields = self._call(reset_key(self.keys), payload, max(self.timeout, 10.0))
        world: dict[str, Any] = _field(fields, "world", reset_key(self.keys))
        return world

    def dump(self) -> dict[str, Any]:
        """The simulator's ground truth now (DESIGN.md ``final``: box, shoes, checks)."""
        world: dict[str, Any] = _field(self._world(), "world", world_key(self.keys))
        return world

    def snapshot(self) -> SceneSnapshot:
        """The full scene now (for ground-truth perception)."""
        try:
            return snapshot_from_json(_field(self._world(), "snapshot", world_key(self.keys)))
        except ValueError as exc:
            raise DeviceError(f"{world_key(self.keys)}: {exc}") from exc

    def info(self) -> dict[str, Any]:
        """Shoe and box type names and possible combinations (asked once, then remembered)."""
        if self._info is None:
            fields = self._world()
            self._info = {k: fields.get(k) for k in ("shoe", "box", "combos")}
        return self._info

    def combos(self) -> list[str]:
        return list(self.info()["combos"] or [])

    def events(self) -> list[dict[str, Any]]:
        return list(self._world().get("events") or [])


def _field(fields: dict[str, Any], name: str, key: str) -> Any:
    if name not in fields:
        raise DeviceError(f"{key}: reply without {name!r}")
    return fields[name]
