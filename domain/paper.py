"""The paper's measured figures (Dong et al., every table it reports), shipped as data in the package.

``paper_tables.json`` beside this module is the one copy: the calibration of the section simulator
(:mod:`cell.bench.calibration`) and the benchmark's report (:mod:`cell.bench.paper`) read their figures
from it, so an installed controller needs nothing outside its package. Counts are out of 10 trials;
null is the paper's N/A (a shoe type with no stable bottom state).
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

TABLES_FILE = "paper_tables.json"


@cache
def paper_tables() -> dict[str, Any]:
    """The whole file as JSON; raises RuntimeError naming the file if the package lacks it or it is broken."""
    source = resources.files(__package__).joinpath(TABLES_FILE)
    try:
        tables = json.loads(source.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise RuntimeError(f"{source}: the paper's tables cannot be read ({exc}); reinstall the package") from exc
    if not isinstance(tables, dict):
        raise RuntimeError(f"{source}: expected a JSON object of tables")
    return tables


def table(name: str) -> Any:
    """One table by its key in the file (KeyError naming the known keys if it has no such table)."""
    tables = paper_tables()
    if name not in tables:
        raise KeyError(f"{TABLES_FILE} has no table {name!r} (tables: {', '.join(tables)})")
    return tables[name]
