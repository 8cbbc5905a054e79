"""Session-wide test settings and the fixtures shared across test packages.

The controller records every pair in the production log by default (``$SHOEPACK_PRODUCTION_LOG``, else
the user's state folder): the suite points it at a file of its own so that no test writes outside
its temporary folders, and the processes tests start inherit that.

Shared here: the repository root, ``cell devices --sim`` processes (``device_process``), and the
scripted stand-ins for the station that the behaviour and tree tests tick against (``tests/fakes.py``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from behaviours import world_model as wm
from cell.runtime.production_log import LOG_PATH_ENV
from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from tests import fakes
from tests.browser import browser  # noqa: F401 (fixture: headless Chromium)
from tests.devices import DEVICES_COMMAND, REPO, DeviceFactory, DeviceProcess
from tests.hal.drivers.fake_ur_fixture import fake_ur, fake_ur_factory  # noqa: F401 (fixtures: a fake UR controller)


@pytest.fixture(autouse=True, scope="session")
def production_log_of_the_suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    path = tmp_path_factory.mktemp("production-log") / "production.sqlite3"
    previous = os.environ.get(LOG_PATH_ENV)
    os.environ[LOG_PATH_ENV] = str(path)
    try:
        yield path
    finally:
        if previous is None:
            os.environ.pop(LOG_PATH_ENV, None)
        else:
            os.environ[LOG_PATH_ENV] = previous


# ------------------------------------------------------------------------------- the repository


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's root folder: where the processes tests start run."""
    return REPO


@pytest.fixture(scope="session")
def devices_command() -> tuple[str, ...]:
    """The command line of the simulated devices process: ``python -m cell devices --sim``."""
    return DEVICES_COMMAND


# ------------------------------------------------------------------------ device processes


def _device_processes() -> Iterator[DeviceFactory]:
    started: list[DeviceProcess] = []

    def start(endpoint: str | None, *extra: str, ready_timeout: float = 30.0,
              command: tuple[str, ...] = DEVICES_COMMAND) -> DeviceProcess:
        device = DeviceProcess(endpoint, *extra, ready_timeout=ready_timeout, command=command)
        started.append(device)
        return device

    try:
        yield start
    finally:
        for device in reversed(started):
            device.stop(timeout=10.0)  # SIGTERM, SIGKILL after 10 s; a no-op for one the test stopped


@pytest.fixture
def device_process() -> Iterator[DeviceFactory]:
    """``device_process(endpoint, *extra, ready_timeout=30.0, command=DEVICES_COMMAND)``: start ``cell devices
    --sim`` (or ``command``) serving on ``endpoint`` (None: ``extra`` says where, ``--zenoh-config FILE``) and
    wait until it is ready.

    A test may stop or kill its processes itself; whatever still runs is stopped at teardown."""
    yield from _device_processes()


@pytest.fixture(scope="module")
def module_device_process() -> Iterator[DeviceFactory]:
    """The same for module-scoped fixtures: its processes are stopped when the module's tests end."""
    yield from _device_processes()


# ------------------------------------------------------------------ scripted station stand-ins


@pytest.fixture
def fake_world() -> type[fakes.FakeWorld]:
    """Two abstract shoes and a box (``fake_world.of(combo, faults)``); skills change it when they finish."""
    return fakes.FakeWorld


@pytest.fixture
def fake_skills() -> type[fakes.FakeSkills]:
    """Skills whose plans are the steps themselves: ``fake_skills(world, polls=1, refuse=None)``."""
    return fakes.FakeSkills


@pytest.fixture
def fake_health() -> type[fakes.FakeHealth]:
    """Station health a test sets (``problem``, ``missing``): ``fake_health()``."""
    return fakes.FakeHealth


@pytest.fixture
def static_source() -> type[fakes.StaticSource]:
    """A perception source that always returns the perception it was given."""
    return fakes.StaticSource


@pytest.fixture
def perceived() -> Callable[[ShoeState, VisibleSide | None, float, float], PerceivedShoe]:
    """``perceived(state, visible, x, y)``: a perceived shoe of that state at (x, y)."""
    return fakes.perceived


@pytest.fixture
def pack_params() -> Callable[..., wm.PackParams]:
    """``pack_params(**changes)``: the packing parameters the fakes use, with ``changes``."""
    return fakes.params


@pytest.fixture
def install() -> Callable[..., wm.PackProgress]:
    """``install(world, skills, health, source, **param_changes)``: a fresh blackboard with the fakes."""
    return fakes.install


@pytest.fixture
def tick_until_done() -> Callable[..., int]:
    """``tick_until_done(root, max_ticks=2000)``: tick a tree until its root ends; returns the ticks."""
    return fakes.tick_until_done


@pytest.fixture
def combo_states() -> dict[str, tuple[tuple[ShoeState, VisibleSide | None], ...]]:
    """Each combination's two (state, visible side) pairs."""
    return fakes.COMBO_STATES


@pytest.fixture
def paper_topples_contact() -> dict[str, int]:
    """The paper's toppling count per combination, with contact-with-the-box reorientation."""
    return fakes.PAPER_TOPPLES_CONTACT


@pytest.fixture
def paper_topples_no_contact() -> dict[str, int]:
    """The paper's toppling count per combination, without it."""
    return fakes.PAPER_TOPPLES_NO_CONTACT

