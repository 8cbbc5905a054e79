"""Small pieces both ends of the transport share: payload access, replies, the timing attachment.

Every published state sample and every camera frame carries an 8+8 byte attachment: the sender's
wall-clock time of publication (``time.time_ns()``, little-endian int64) and a sequence number
(uint64), so a receiver on the same machine can measure latency and count lost samples. The arm
server takes the stamp just before it reads the state, so a receiver also knows the state is no
older than the stamp (``ZenohArm.read_state_since``).
"""

from __future__ import annotations

import logging
import struct
import time
from typing import Any

import zenoh

from hal.messages import dumps

log = logging.getLogger("hal.transport")

JSON = zenoh.Encoding.APPLICATION_JSON
BYTES = zenoh.Encoding.APPLICATION_OCTET_STREAM

_STAMP = struct.Struct("<qQ")


def stamp_attachment(seq: int) -> bytes:
    """The timing attachment for sample number ``seq``, stamped now."""
    return _STAMP.pack(time.time_ns(), seq)


def read_stamp(attachment: zenoh.ZBytes | None) -> tuple[int, int] | None:
    """(wall-clock ns at publication, seq) from a timing attachment, or None if absent or foreign."""
    if attachment is None:
        return None
    raw = attachment.to_bytes()
    if len(raw) != _STAMP.size:
        return None
    wall_ns, seq = _STAMP.unpack(raw)
    return int(wall_ns), int(seq)


def query_payload(query: zenoh.Query) -> bytes:
    payload = query.payload
    return b"" if payload is None else payload.to_bytes()


def refusal(error: str, **fields: Any) -> bytes:
    """An ``ok: false`` reply (shoepack.reply/1) with extra fields, e.g. the arm state after a stop."""
    return dumps({"schema": "shoepack.reply/1", "ok": False, "error": error, **fields})


def send_reply(query: zenoh.Query, payload: bytes, *, encoding: zenoh.Encoding = JSON,
               attachment: bytes | None = None, key: str | None = None) -> None:
    """Reply and drop the query (finalising it at the querier); a querier that left is only logged.

    ``key``: the key the reply names, for a queryable that a wildcard query reached (``shoepack/*/cell/state``
    from a line view: the reply says which cell answered); default the query's own key.
    """
    try:
        query.reply(query.key_expr if key is None else key, payload, encoding=encoding, attachment=attachment)
    except zenoh.ZError as exc:
        log.debug("reply on %s not delivered: %s", query.key_expr, exc)
    finally:
        try:
            query.drop()  # type: ignore[no-untyped-call]
        except zenoh.ZError:  # already dropped
            pass
