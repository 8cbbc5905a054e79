"""The ``browser`` fixture: headless Chromium: the Debian package's browser driven by Playwright, no browser download.

Where ``/usr/bin/chromium`` is missing the tests skip with the reason, except where ``.ci/run`` sets
``SHOEPACK_REQUIRE_BROWSER=1``: there a missing browser fails them.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
REQUIRE_ENV = "SHOEPACK_REQUIRE_BROWSER"


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    """A headless Chromium (playwright.sync_api.Browser), shared by the session's tests; each opens its own page."""
    if not CHROMIUM.exists():
        message = f"{CHROMIUM} is missing (Debian package chromium; .ci/run installs it)"
        if os.environ.get(REQUIRE_ENV) == "1":
            pytest.fail(f"{message}, and {REQUIRE_ENV}=1 makes that a failure")
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"], timeout=60_000)
        try:
            yield chromium
        finally:
            chromium.close()
