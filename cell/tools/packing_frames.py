"""Labelled camera frames of simulated packing: training data for what random scenes never show.

Random scenes (perception.synth) keep shoes apart and off the box. Packing does not: a toppled shoe
comes to rest against the box, a contact drop leaves one on the rim for a moment, and the packed pair
nests in the box, each shoe's upper over the middle. The camera sees all of that, so KeypointNet has to
be trained on it. Here the packing trees run on the world's own truth (oracle perception, with a
little noise so episodes differ) and every frame the camera would have seen is rendered with its
labels into a COCO keypoints folder that ``cell perception train`` reads like any other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cell.bench.suites import combos_for, paper_shoes
from cell.runtime.pairs import pack_pair
from cell.station import DirectStation
from domain.catalogue import load_shoe
from domain.perceived import Perception
from hal.sim.render import Renderer
from perception.dataset import CocoWriter
from perception.provenance import DataOrigin
from trees.loader import load_tree

PERCEPTION_NOISE_M = 0.004
"""Oracle keypoint noise: enough for the skills' outcomes, and so the frames, to differ between episodes."""


class _RecordingPerception:
    """A perception source that also renders the world it perceives, labelled, into a dataset."""

    def __init__(self, source: Any, station: DirectStation, renderer: Renderer, writer: CocoWriter) -> None:
        self.source = source
        self.station = station
        self.renderer = renderer
        self.writer = writer
        self.frames = 0

    def perceive(self) -> Perception:
        snapshot = self.station.world.snapshot()
        color, depth, labels = self.renderer.render_labelled(snapshot)
        in_view = [label for label in labels if label.in_view]  # the pipeline gives no pose to the others
        if in_view:
            self.writer.add(color, depth, in_view, snapshot)
            self.frames += 1
        result: Perception = self.source.perceive()
        return result


def write_packing_frames(out: str | Path, pairs: int, seed: int = 0, shoes: tuple[str, ...] | None = None,
                         progress: bool = False) -> tuple[Path, int]:
    """Pack ``pairs`` pairs (shoe types in turn, default the catalogue's ``paper_shoes``; random combinations,
    seeds from ``seed``) and write every perceived frame; returns the annotation file and the number of frames."""
    shoes = paper_shoes() if shoes is None else shoes
    if pairs <= 0:
        raise ValueError(f"pairs: need at least one, got {pairs}")
    renderer = Renderer(seed=seed)
    writer = CocoWriter(out, renderer.intrinsics, renderer.world_T_camera,
                        origin=DataOrigin("packing", seed, pairs))
    rng = np.random.default_rng(seed)
    trees = {shoe: load_tree(shoe) for shoe in shoes}
    frames = 0
    for i in tqdm(range(pairs), desc="packing", unit="pair", disable=not progress):
        shoe = shoes[i % len(shoes)]
        combos = combos_for(shoe)
        combo = combos[int(rng.integers(len(combos)))]
        station = DirectStation.create(shoe, load_shoe(shoe).default_box, seed=seed + i, noise_m=PERCEPTION_NOISE_M)
        recording = _RecordingPerception(station.perception, station, renderer, writer)
        station.perception = recording
        try:
            pack_pair(station, trees[shoe], combo, seed + i, quiet=True)
        finally:
            station.close()
        frames += recording.frames
    return writer.close(), frames
