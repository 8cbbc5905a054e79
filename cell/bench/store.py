"""Resumable result storage for benchmark runs: one JSON line per finished trial.

A trial is identified by its key (suite, configuration, seed). Results are appended and flushed as
each trial finishes, so a killed run loses at most the trials in flight; a rerun with the same
--out skips every key already there. A torn last line (killed mid-write) is ignored.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def trial_key(spec: dict[str, Any]) -> str:
    """Stable identity of a trial spec (sorted JSON)."""
    return json.dumps(spec, sort_keys=True, separators=(",", ":"))


class ResultStore:
    """Append-only JSONL of {"key": ..., "spec": ..., "result": ...} records."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._records: dict[str, dict[str, Any]] = {}
        if path.exists():
            for record in self._read(path):
                self._records[record["key"]] = record
            self._end_torn_line()

    @staticmethod
    def _read(path: Path) -> Iterator[dict[str, Any]]:
        with path.open(encoding="utf-8") as f:
            for line in f:
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line torn by a kill; that trial runs again
                if isinstance(record, dict) and "key" in record and "result" in record:
                    yield record

    def _end_torn_line(self) -> None:
        """Terminate a last line cut by a kill, so the next record starts on a line of its own."""
        with self.path.open("rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() == 0:
                return
            f.seek(-1, os.SEEK_END)
            torn = f.read(1) != b"\n"
        if torn:
            with self.path.open("a", encoding="utf-8") as f:
                f.write("\n")

    def done(self, spec: dict[str, Any]) -> bool:
        return trial_key(spec) in self._records

    def add(self, spec: dict[str, Any], result: dict[str, Any]) -> None:
        record: dict[str, Any] = {"key": trial_key(spec), "spec": spec, "result": result}
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(record, separators=(",", ":")) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self._records[record["key"]] = record

    def records(self) -> list[dict[str, Any]]:
        return list(self._records.values())
