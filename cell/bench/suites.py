"""Benchmark suites: the trial specs of each suite and the module-level trial functions that run them.

Trial functions build their own station in the worker process and return the JSON summary of one
pair (``cell.commands.run.pack_pair``), so a suite is just a list of specs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from domain.catalogue import default_shoe, load_shoe, paper_shoes
from domain.scene import COMBINATIONS

__all__ = ["OPEN_LOOP_OVERRIDES", "combos_for", "counts_specs", "default_shoe", "pack_trial", "packing_specs",
           "paper_shoes"]

OPEN_LOOP_OVERRIDES = {"max_retries_per_step": 0, "max_retries_per_pair": 0}
"""The paper's planner re-plans nothing: any step that misses its goal ends the pair."""


def combos_for(shoe: str) -> list[str]:
    """Combinations the shoe type can start in (only those of its file's ``stable_states``)."""
    model = load_shoe(shoe)
    return [c for c in COMBINATIONS if all(model.has_state(s.split("-")[0]) for s in c.split("+"))]


def packing_specs(trials: int, seed: int, shoes: tuple[str, ...] | None = None,
                  combos: tuple[str, ...] | None = None, perception: str = "oracle",
                  noise_m: float = 0.0) -> list[dict[str, Any]]:
    """Every (shoe, combination, mode, seed) trial; ``shoes`` default to the catalogue's ``paper_shoes``.

    ``noise_m`` (oracle only) adds seeded keypoint noise of that standard deviation to the truth: how
    much the trees and skills tolerate a perception that is right on average but not exact. It is
    written into a spec only when set, so the results of earlier runs still resume.
    """
    if noise_m and perception != "oracle":
        raise ValueError(f"--noise-m {noise_m} applies to oracle perception only, not {perception}")
    specs = []
    for shoe in paper_shoes() if shoes is None else shoes:
        for combo in combos_for(shoe):
            if combos is not None and combo not in combos:
                continue
            for mode in ("closed_loop", "open_loop"):
                for i in range(trials):
                    spec = {"suite": "packing", "shoe": shoe, "combo": combo, "mode": mode, "contact": True,
                            "seed": seed + i, "perception": perception}
                    specs.append(spec | {"noise_m": noise_m} if noise_m else spec)
    return specs


def counts_specs(seed: int, shoe: str | None = None, trials: int = 3) -> list[dict[str, Any]]:
    """Toppling-count trials of one type (default: the catalogue's ``default_shoe``), with and without contact."""
    shoe = default_shoe() if shoe is None else shoe
    return [{"suite": "counts", "shoe": shoe, "combo": combo, "mode": "closed_loop", "contact": contact,
             "seed": seed + i}
            for combo in combos_for(shoe) for contact in (True, False) for i in range(trials)]


def pack_trial(spec: dict[str, Any], record: Path | None = None) -> dict[str, Any]:
    """One pair on a fresh in-process station (same world, physics, skills and tree as `cell run`), as
    `cell run --json` reports it; with ``record``, its frames and tree recorded there as `cell run
    --record DIR` does (the bench does that again for the pairs that failed: a pair is repeatable)."""
    from cell.bench.audit import AuditedPerception
    from cell.runtime.pairs import pack_pair
    from cell.station import DirectStation
    from trees.loader import load_tree

    overrides: dict[str, Any] = {}
    if not spec["contact"]:
        overrides["use_contact"] = False
    if spec["mode"] == "open_loop":
        overrides.update(OPEN_LOOP_OVERRIDES)
    model = load_shoe(spec["shoe"])
    tree = load_tree(model.name, overrides=overrides or None)
    perception = spec.get("perception", "oracle")
    if perception == "keypointnet":  # one inference thread per worker: the bench runs a worker per core
        import torch

        torch.set_num_threads(1)
    station = DirectStation.create(spec["shoe"], model.default_box, seed=spec["seed"],
                                   noise_m=spec.get("noise_m", 0.0), perception=perception)
    recorder = None
    if record is not None:
        from cell.runtime.observers import Observers
        from cell.tools.observing import attach_observers
        from cell.tools.record import Recorder
        from domain.scene import default_camera_pose

        recorder = Recorder(record)
        recorder.start_pair(0)
        attach_observers(station, Observers([recorder]), default_camera_pose(), {})
    audit = None
    if perception == "keypointnet":  # where the camera went wrong unnoticed (the bench alone reads the truth)
        audit = AuditedPerception(station.perception, station.world)
        station.perception = audit
    try:
        summary = pack_pair(station, tree, spec["combo"], spec["seed"], quiet=True, recorder=recorder)
        if recorder is not None:
            recorder.summary(summary)
    finally:
        station.close()
    summary.pop("final", None)  # the report needs outcomes, not world dumps
    if audit is not None:
        summary["misreads"] = [m.to_json() for m in audit.misreads]
    return summary


FRAMES_LIMIT = 40
"""At most this many failed pairs are recorded again per bench run (each a second or two)."""


def record_failures(records: list[dict[str, Any]], out: Path, limit: int = FRAMES_LIMIT) -> int:
    """Record the failed closed-loop camera pairs again under ``out/<shoe>-<combo>-seed<N>/`` and set each
    one's ``frames`` to the picture of the frame where perception first went wrong unnoticed (its first
    misread), else of its last perception. Returns how many were recorded (folders already there are
    reused: a resumed bench does not record twice)."""
    done = 0
    for r in records:
        result, spec = r["result"], r["spec"]
        if result.get("success") or spec["mode"] != "closed_loop" or done >= limit:
            continue
        folder = out / f"{spec['shoe']}-{spec['combo']}-seed{spec['seed']}"
        if not (folder / "pair-000").is_dir():
            again = pack_trial(spec, record=folder)
            done += 1
            if again.get("failure") != result.get("failure"):  # a pair is repeatable; say so if one was not
                result["frames_differ"] = f"the recorded re-run ended otherwise: {again.get('failure')}"
        pictures = sorted((folder / "pair-000").glob("perceive-*.png"))
        if not pictures:
            continue
        misreads = result.get("misreads") or []
        first = misreads[0]["perception"] if misreads else len(pictures)
        picture = pictures[min(first, len(pictures)) - 1]
        result["frames"] = str(picture.relative_to(out.parent))
    return done
