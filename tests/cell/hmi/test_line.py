"""A line of three cells behind zenoh's router, and one HMI that sees them all.

Processes as on a line: `cell router` on 127.0.0.1, three controllers (`cell run --router ...
--cell-id lineN`, each with its embedded simulated station) and the HMI served by this test as the
router's client. The line view lists every cell with its state; a command sent to one cell reaches
that cell only (it packs a pair, the others stay Stopped); in the browser the line page lists the
three cells and opens one.
"""

from __future__ import annotations

import json
import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import httpx
import pytest

from cell.hmi.server import HmiServer
from hal.transport.config import free_loopback_endpoint, free_loopback_port, loopback_config
from tests.arm_motion import stop_controller
from tests.waiting import wait_until

if TYPE_CHECKING:
    from playwright.sync_api import Browser

pytestmark = pytest.mark.slow

CELLS = ("line1", "line2", "line3")
WAIT_S = 120.0
"""Hang guard: controllers starting (imports, station), a pair packing."""


@dataclass
class Line:
    hmi: HmiServer
    router: str


@pytest.fixture
def line(tmp_path: Path, repo_root: Path) -> Iterator[Line]:
    router_endpoint = free_loopback_endpoint()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    router = subprocess.Popen([sys.executable, "-m", "cell", "router", "--listen", router_endpoint], cwd=repo_root,
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    controllers: list[subprocess.Popen[str]] = []
    hmi = None
    try:
        _wait_for_line(router, "cell router: routing on")
        for i, cell_id in enumerate(CELLS):
            controllers.append(subprocess.Popen(
                [sys.executable, "-m", "cell", "run", "--router", router_endpoint, "--cell-id", cell_id,
                 "--seed", str(2 + i), "--combo", "side+bottom", "--perception", "oracle", "--wait-s", "300",
                 "--log", str(tmp_path / f"{cell_id}.sqlite3")],
                cwd=repo_root, env=env, stdout=(tmp_path / f"{cell_id}.log").open("w"), stderr=subprocess.STDOUT,
                text=True))
        hmi = HmiServer(loopback_config(connect=[router_endpoint], mode="client"), "127.0.0.1",
                        free_loopback_port(), default_cell=CELLS[0]).start()
        yield Line(hmi, router_endpoint)
    finally:
        if hmi is not None:
            hmi.stop()
        for controller in controllers:
            stop_controller(controller)
        for cell_id in CELLS:
            log = tmp_path / f"{cell_id}.log"
            print(f"--- {cell_id}:\n{log.read_text()[-2000:] if log.exists() else '(no output)'}")
        router.send_signal(signal.SIGINT)
        try:
            router.wait(timeout=10)
        except subprocess.TimeoutExpired:
            router.kill()
            router.wait(timeout=10)
        assert router.stdout is not None
        router.stdout.close()


def _wait_for_line(process: subprocess.Popen[str], start: str) -> None:
    assert process.stdout is not None
    with selectors.DefaultSelector() as selector:
        selector.register(process.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            if selector.select(timeout=0.1):
                line = process.stdout.readline()
                if line.startswith(start):
                    return
                assert line or process.poll() is None, f"the process exited ({process.returncode})"
    raise AssertionError(f"no {start!r} within {WAIT_S} s")


def test_the_line_view_sees_every_cell_and_a_command_reaches_only_its_cell(line: Line, browser: Browser,
                                                                          repo_root: Path) -> None:
    api = httpx.Client(base_url=line.hmi.url, timeout=30.0)

    def states() -> dict[str, str | None]:
        return {c["cell_id"]: c["state"] for c in api.get("/api/cells").json()}

    wait_until(lambda: states() == dict.fromkeys(CELLS, "Stopped"), "three Stopped cells on the line", timeout=WAIT_S)

    page = browser.new_page(viewport={"width": 1200, "height": 600})
    try:
        page.goto(f"{line.hmi.url}/line")
        page.wait_for_function("document.querySelectorAll('[data-testid=cells] tr').length === 3", timeout=30_000)
        assert page.locator("[data-testid=cells] tr").all_inner_texts()[1].startswith("line2")
        page.click("[data-testid=cells] tr[data-cell=line2] a")
        page.wait_for_url(f"{line.hmi.url}/cell/line2")
        page.wait_for_selector("[data-testid=state][data-state=Stopped]", timeout=30_000)
        assert page.locator("#cell-id").inner_text() == "line2"
    finally:
        page.close()

    assert api.post("/api/command", json={"command": "reset", "cell": "line2"}).status_code == 200
    wait_until(lambda: states()["line2"] == "Idle", "line2 Idle", timeout=WAIT_S)
    assert api.post("/api/command", json={"command": "start", "cell": "line2"}).status_code == 200
    wait_until(lambda: (api.get("/api/figures", params={"cell": "line2"}).json()["figures"] or {}).get("cycles") == 1,
               "line2 packing a pair", timeout=WAIT_S)
    figures = api.get("/api/figures", params={"cell": "line2"}).json()["figures"]
    assert figures["pairs_packed"] == 1
    assert states()["line1"] == states()["line3"] == "Stopped"  # the command went to line2 alone
    rows = {c["cell_id"]: c for c in api.get("/api/cells").json()}
    assert rows["line2"]["pairs_packed"] == 1 and rows["line1"]["pairs_packed"] in (None, 0)

    status = subprocess.run([sys.executable, "-m", "cell", "command", "status", "--router", line.router,
                             "--cell-id", "line3", "--json"], cwd=repo_root, capture_output=True, text=True,
                            timeout=WAIT_S)
    assert status.returncode == 0, status.stderr
    assert json.loads(status.stdout)["state"] == "Stopped"  # `cell command` reaches a cell through the router too
