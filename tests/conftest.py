"""Session-wide test settings.

The controller records every pair in the production log by default (``$SHOEPACK_PRODUCTION_LOG``, else
the user's state folder): the suite points it at a file of its own so that no test writes outside
its temporary folders, and the processes tests start inherit that.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from cell.runtime.production_log import LOG_PATH_ENV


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
