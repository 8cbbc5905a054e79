"""The operator's page in a real browser, on a cell of three processes as on a station.

The simulated devices (`cell devices --sim`, real time x2), the controller (`cell run --config ...
--control ...`, the camera and KeypointNet perceiving, as a station does) and the HMI served by this
test, which drives headless Chromium like an operator: the page shows Stopped with only Reset and
Abort enabled; a command the page offered a moment ago but the cell no longer takes (a stale button)
is refused on screen with the controller's reason; Reset brings Idle, Start packs a pair while the
camera frame, the tree and the pair's steps update; Hold in the second pair holds, and the arm's own
state (this test listens to ``arm/state`` on the devices' endpoint) shows no motion after the cell
is Held. A screenshot of the page is written.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from cell.hmi.server import HmiServer
from hal.transport.config import free_loopback_endpoint, free_loopback_port, loopback_config, open_session
from hal.transport.keys import KeySpace
from tests.arm_motion import STILL, ArmRecorder, stop_controller
from tests.devices import sim_station_config

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

    from tests.devices import DeviceFactory

pytestmark = pytest.mark.slow

KEYS = KeySpace("hmi2")
WAIT_MS = 120_000
"""Hang guard for the page to show a state or an update (a pair takes ~10 s here)."""
QUIET_S = 1.0
"""How long after Held the arm must stay exactly where it halted."""


@dataclass
class Station:
    hmi: HmiServer
    arm: ArmRecorder
    controller: subprocess.Popen[str]


@pytest.fixture
def station(tmp_path: Path, device_process: DeviceFactory, repo_root: Path) -> Iterator[Station]:
    device_endpoint, control_endpoint = free_loopback_endpoint(), free_loopback_endpoint()
    devices = device_process(device_endpoint, "--cell-id", KEYS.cell_id, "--time-scale", "2", "--seed", "4")
    config = sim_station_config(tmp_path / "station.toml", KEYS.cell_id, device_endpoint)
    output = tmp_path / "controller.log"
    controller = subprocess.Popen(
        [sys.executable, "-m", "cell", "run", "--config", str(config), "--control", control_endpoint,
         "--combo", "side+bottom", "--seed", "4", "--pairs", "2", "--wait-s", "300",
         "--log", str(tmp_path / "production.sqlite3")],
        cwd=repo_root, stdout=output.open("w"), stderr=subprocess.STDOUT, text=True)
    watcher = open_session(loopback_config(connect=[device_endpoint]))
    arm = ArmRecorder()
    subscriber = watcher.declare_subscriber(KEYS.arm_state, arm)
    hmi = HmiServer(loopback_config(connect=[control_endpoint]), "127.0.0.1", free_loopback_port(),
                    default_cell=KEYS.cell_id)
    try:
        hmi.start()
        yield Station(hmi, arm, controller)
    finally:
        hmi.stop()
        subscriber.undeclare()
        watcher.close()
        stop_controller(controller)
        print(f"--- the controller's output ({output}):\n{output.read_text()[-4000:]}")
        assert devices.stop() == 0


def test_an_operator_packs_a_pair_and_holds_from_the_page(station: Station, browser: Browser,
                                                          tmp_path: Path) -> None:
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    try:
        page.goto(f"{station.hmi.url}/", timeout=WAIT_MS)
        wait_state(page, "Stopped", station)
        assert enabled_buttons(page) == ["abort", "reset"]
        assert "Press Reset" in page.get_by_test_id("guidance").inner_text()

        # a stale button: Start as if the page had not yet heard the cell stop
        page.evaluate("document.querySelector('button[data-command=start]').disabled = false")
        page.click("button[data-command=start]")
        message = page.get_by_test_id("message")
        message.wait_for(state="visible", timeout=WAIT_MS)
        assert "start refused (409)" in message.inner_text() and "not valid in state Stopped" in message.inner_text()
        wait_state(page, "Stopped", station)

        page.click("button[data-command=reset]")
        wait_state(page, "Idle", station)
        assert "press Start" in page.get_by_test_id("guidance").inner_text()
        page.click("button[data-command=start]")
        wait_state(page, "Execute", station)
        assert enabled_buttons(page) == ["stop", "hold", "suspend", "abort"]

        page.wait_for_function("document.querySelector('[data-testid=frame]').naturalWidth === 640",
                               timeout=WAIT_MS)  # a camera frame with the perception drawn
        page.wait_for_selector("[data-testid=tree] .node[data-status=RUNNING]", timeout=WAIT_MS)
        page.wait_for_function("document.querySelectorAll('[data-testid=steps] tr').length >= 1", timeout=WAIT_MS)
        page.wait_for_function("document.getElementById('figures').textContent.includes('1 of 1')", timeout=WAIT_MS)
        assert "success" in page.locator("#last-pairs tr").first.inner_text()  # pair 1 packed
        assert int(page.get_by_test_id("frame").get_attribute("data-seq") or 0) >= 2  # the frame followed the pair

        # pair 2: hold while the arm moves in the tree's first skill (motion 1 may be the move home)
        started = time.monotonic()
        station.arm.wait_until(lambda: station.arm.motions_started(started) >= 2, "a skill's motion in pair 2",
                               timeout=WAIT_MS / 1000)
        time.sleep(0.1)
        sent = time.monotonic()
        page.click("button[data-command=hold]")
        wait_state(page, "Held", station)
        held = time.monotonic()
        assert enabled_buttons(page) == ["stop", "unhold", "abort"]
        assert "Unhold" in page.get_by_test_id("guidance").inner_text()
        halted = [s for s in station.arm.since(sent) if s.speed <= STILL and s.mode != "moving"]
        assert halted, "the arm reported no halted state between Hold and Held"
        station.arm.wait_until(lambda: bool(station.arm.since(held + QUIET_S)), "arm/state through the quiet window")
        moved = [s for s in station.arm.since(held) if s.speed > STILL or s.mode == "moving" or s.q != halted[0].q]
        assert not moved, f"the arm moved after the cell was Held: {moved[0]}"

        shot = tmp_path / "hmi.png"
        page.screenshot(path=str(shot), full_page=True)
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
    finally:
        page.close()


def wait_state(page: Page, state: str, station: Station) -> None:
    """Until the page's state badge says ``state`` (fails at once if the controller exited)."""
    assert station.controller.poll() is None, _output(station.controller)
    page.wait_for_selector(f"[data-testid=state][data-state={state}]", timeout=WAIT_MS)


def enabled_buttons(page: Page) -> list[str]:
    result: Any = page.evaluate(
        "[...document.querySelectorAll('#buttons button')].filter(b => !b.disabled).map(b => b.dataset.command)")
    return [str(name) for name in result]


def _output(process: subprocess.Popen[str]) -> str:
    stop_controller(process)
    return f"the controller exited ({process.returncode})"
