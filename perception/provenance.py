"""Where data and weights came from, so that an evaluation never scores frames the weights learnt from.

Every dataset folder the renderer writes records its **origin** in its annotation file: the generator
(``synth``: random scenes, frame i of ``write_dataset(seed)``; ``packing``: the frames of pairs packed
with seeds ``seed .. seed + pairs - 1``) and its seeds. Training stores the origins of its folders in
the weights (``extra["provenance"]``, with the commit it ran on), calibration adds the folders it
chose the threshold on. :func:`check_unseen` refuses to evaluate on data whose seeds overlap those.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

GENERATORS = ("synth", "packing")


@dataclass(frozen=True)
class DataOrigin:
    """What made a dataset: the generator and the seeds ``first .. first + count - 1`` (synth: one seed)."""

    generator: str
    first_seed: int
    seeds: int = 1

    def __post_init__(self) -> None:
        if self.generator not in GENERATORS:
            raise ValueError(f"generator {self.generator!r}: expected one of {', '.join(GENERATORS)}")
        if self.seeds < 1:
            raise ValueError(f"seeds: a dataset comes from at least one seed, got {self.seeds}")

    def overlaps(self, other: DataOrigin) -> bool:
        """The same generator with a seed in common: the same scenes or pairs, frame for frame."""
        return self.generator == other.generator and self.first_seed < other.first_seed + other.seeds \
            and other.first_seed < self.first_seed + self.seeds

    def describe(self) -> str:
        last = self.first_seed + self.seeds - 1
        return f"{self.generator} seed {self.first_seed}" + (f"-{last}" if last != self.first_seed else "")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, obj: Any) -> DataOrigin:
        if not isinstance(obj, dict):
            raise ValueError(f"a data origin is a JSON object, got {obj!r:.60}")
        return cls(str(obj.get("generator")), int(obj.get("first_seed", -1)), int(obj.get("seeds", 1)))


def dataset_origin(root: str | Path) -> DataOrigin | None:
    """The origin a dataset folder's annotation file records, or None (labelled by hand, or older)."""
    from perception.dataset import ANNOTATIONS

    path = Path(root) / ANNOTATIONS if Path(root).is_dir() else Path(root)
    try:
        origin = json.loads(path.read_text(encoding="utf-8")).get("info", {}).get("origin")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    return None if origin is None else DataOrigin.from_json(origin)


def weights_provenance(folders: list[str], origins: list[DataOrigin | None]) -> dict[str, Any]:
    """What training stores in the weights: each folder with its origin, and the commit it ran on."""
    return {"data": [{"folder": f, "origin": None if o is None else o.to_json()} for f, o in zip(folders, origins,
                                                                                              strict=True)],
            "commit": _commit()}


def seen_origins(extra: dict[str, Any]) -> list[tuple[str, DataOrigin]]:
    """Every (folder, origin) the weights were trained or calibrated on, as their metadata records it."""
    seen = []
    for key in ("provenance", "threshold_provenance"):
        for entry in (extra.get(key) or {}).get("data", []):
            if entry.get("origin") is not None:
                seen.append((str(entry.get("folder")), DataOrigin.from_json(entry["origin"])))
    return seen


def check_unseen(extra: dict[str, Any], origin: DataOrigin | None, what: str) -> None:
    """ValueError when ``origin`` shares seeds with data the weights learnt from or were calibrated on."""
    if origin is None:
        return
    for folder, seen in seen_origins(extra):
        if origin.overlaps(seen):
            raise ValueError(f"{what} ({origin.describe()}) overlaps {folder} ({seen.describe()}), which these "
                             "weights were trained or calibrated on: evaluate on other seeds")


def _commit() -> str | None:
    """The checkout's commit (None outside a git checkout); the working tree may differ from it."""
    try:
        done = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                              capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() or None
