"""`cell devices --sim` in a child process, for the tests that need the devices in another process.

Imported only by ``tests/conftest.py``, whose ``device_process`` fixtures start these and always stop
them at teardown.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEVICES_COMMAND: tuple[str, ...] = (sys.executable, "-m", "cell", "devices", "--sim")
REAL_DEVICES_COMMAND: tuple[str, ...] = (sys.executable, "-m", "cell", "devices")
"""Followed by ``--config STATION_TOML``: the real drivers (tests point them at a fake UR controller)."""


class DeviceProcess:
    """`cell devices --sim` in a child process; stopped by its test, and always by the fixture that started it."""

    def __init__(self, endpoint: str | None, *extra: str, ready_timeout: float = 30.0,
                 command: tuple[str, ...] = DEVICES_COMMAND) -> None:
        """``endpoint`` None: ``extra`` says where the devices serve (``--zenoh-config FILE``, ``--config``)."""
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        where = () if endpoint is None else ("--endpoint", endpoint)
        self.proc = subprocess.Popen([*command, *where, *extra], cwd=REPO, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.ready_line = self._wait_ready(ready_timeout)

    def _wait_ready(self, timeout: float) -> str:
        assert self.proc.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline:
                if sel.select(timeout=0.1):
                    line = self.proc.stdout.readline()
                    if line.startswith("devices ready"):
                        return line
                    if line == "" and self.proc.poll() is not None:
                        break
            self.stop()
            raise AssertionError(f"device process not ready within {timeout} s; stderr: {self.stderr()}")
        finally:
            sel.close()

    def stderr(self) -> str:
        if self.proc.poll() is None or self.proc.stderr is None:
            return ""
        return self.proc.stderr.read()

    def kill(self) -> None:
        """SIGKILL: the process dies without undeclaring anything."""
        self.proc.kill()
        self.proc.wait(timeout=10)

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, then SIGKILL if it does not end in ``timeout``; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()
        return int(self.proc.returncode)


DeviceFactory = Callable[..., DeviceProcess]
"""What the ``device_process`` fixtures are: ``(endpoint, *extra, ready_timeout=30.0) -> DeviceProcess``."""


def sim_station_config(path: Path, cell_id: str, device_endpoint: str, perception: str | None = None) -> Path:
    """Write a station file at ``path`` for a controller reaching `cell devices --sim` at ``device_endpoint``."""
    text = f'[station]\ncell_id = "{cell_id}"\nsimulated = true\n\n[zenoh]\nconnect = ["{device_endpoint}"]\n'
    if perception is not None:
        text += f'\n[perception]\nmode = "{perception}"\n'
    path.write_text(text, encoding="utf-8")
    return path
