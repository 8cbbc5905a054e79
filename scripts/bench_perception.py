"""Benchmark of the perception stack on this machine (prints; not a test).

KeypointNet inference per shoe crop (goal >= 36 fps, the paper's RTX 3080 figure), keypoint
post-processing per second (goal >= 10,000/s; paper 346 fps), a whole-frame perception (detect +
two shoes + box) and the renderer's frame time.

    .venv/bin/python scripts/bench_perception.py [--weights W] [--frames 20] [--threads 2]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import torch

from hal.messages import D415_COLOR_640x480, RgbdFrame
from hal.sim.render import Renderer
from perception.detect import decode_heatmaps
from perception.geometry import HEEL, TOE, classify_state, grasp_yaw, shoe_position
from perception.pipeline import KeypointModel, Perceiver
from perception.synth import random_snapshot


def _rate(fn: Callable[[], object], seconds: float = 2.0, warmup: int = 3) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    times = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    arr = np.array(times)
    return 1.0 / float(np.median(arr)), float(np.percentile(arr, 95)) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default=None)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model = KeypointModel(args.weights)
    rng = np.random.default_rng(0)
    crop = rng.integers(0, 255, (1, model.size, model.size, 3), dtype=np.uint8)
    fps, p95 = _rate(lambda: model(crop))
    print(f"KeypointNet, one {model.size}x{model.size} crop:      {fps:8.1f} /s  (p95 {p95:.1f} ms; goal >= 36)")
    pair = np.repeat(crop, 2, axis=0)
    fps2, _ = _rate(lambda: model(pair))
    print(f"KeypointNet, two crops in one batch:   {2 * fps2:8.1f} crops/s")

    heat = rng.random((1, 5, model.size, model.size)).astype(np.float32)
    conf = rng.uniform(0, 1, 5)
    kp_w = np.column_stack([rng.uniform(0.3, 0.8, 5), rng.uniform(-0.3, 0.1, 5), rng.uniform(0, 0.1, 5)])

    def post() -> None:
        classify_state(conf, 0.5, kp_w)
        grasp_yaw(kp_w[HEEL], kp_w[TOE])
        shoe_position(kp_w[TOE], kp_w[HEEL], 0.0)

    rate, _ = _rate(post, 1.0)
    print(f"keypoints -> state, pose, grasp yaw:   {rate:8.0f} /s  (goal >= 10,000)")
    rate, _ = _rate(lambda: decode_heatmaps(heat), 1.0)
    print(f"heat maps -> keypoints (decode):       {rate:8.0f} /s")

    renderer = Renderer(seed=5)
    perceiver = Perceiver(args.weights, model=model)
    snaps = [random_snapshot(rng, renderer) for _ in range(args.frames)]
    frames = [renderer.render(s) for s in snaps]
    t = time.perf_counter()
    for s in snaps:
        renderer.render(s)
    render_ms = (time.perf_counter() - t) / len(snaps) * 1e3
    totals, ok = [], 0
    for color, depth in frames:
        result = perceiver.perceive(RgbdFrame(color, depth, D415_COLOR_640x480))
        totals.append(result.timings_ms["total_ms"])
        ok += result.ok
    print(f"whole frame (detect + 2 shoes + box):  {np.median(totals):8.1f} ms median, "
          f"{np.percentile(totals, 95):.1f} ms p95 ({ok}/{len(frames)} frames without problems)")
    print(f"renderer, one 640x480 RGB-D frame:     {render_ms:8.1f} ms")


if __name__ == "__main__":
    main()
