"""Seconds per settled 20-object scene (warm decomposition cache) and decomposition cost.

    python benchmarks/bench_scenes.py [--scenes 5] [--decompose 8]

Prints (one core):
- the one-off convex decomposition cost per object (cold, a fresh cache folder);
- CPU seconds per settled 20-object scene with rest detection (target <= 5 s);
- the same scenes with a fixed-length settle (10 s simulated after the last drop, what a
  fixed-step-count settle has to budget), as the in-run reference.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=5)
    parser.add_argument("--decompose", type=int, default=8, help="objects decomposed cold")
    args = parser.parse_args()

    from simmees.assets import ObjectLibrary, decomposition
    from simmees.config import SceneConfig
    from simmees.generation import physics
    from simmees.generation.scene import generate_scene

    lib = ObjectLibrary.builtin()
    print(lib)

    rng = np.random.default_rng(0)
    picks = rng.choice(len(lib), size=args.decompose, replace=False)
    saved = os.environ.get("SIMMEES_CACHE")
    with tempfile.TemporaryDirectory() as cold:
        os.environ["SIMMEES_CACHE"] = cold
        costs = {1: [], 2: [], 3: []}
        for i in picks:
            asset = lib[int(i)]
            _ = asset.mesh
            t = time.perf_counter()
            decomposition.decomposition_path(asset)
            costs[asset.level].append(time.perf_counter() - t)
    if saved is None:
        os.environ.pop("SIMMEES_CACHE", None)
    else:
        os.environ["SIMMEES_CACHE"] = saved
    for level, c in costs.items():
        if c:
            print(f"decomposition, level {level}: {np.mean(c):.2f} s per object (n={len(c)})")

    cfg = SceneConfig(min_objects=20, max_objects=20)
    fixed = SceneConfig(min_objects=20, max_objects=20, rest_duration=1e9, settle_timeout=10.0)
    client, _ = physics.connect()
    for s in range(args.scenes):  # warm the cache for these scenes
        generate_scene(lib, s, 0, cfg, client=client)

    def timed(c: SceneConfig) -> tuple[float, float]:
        cpu, kept = [], []
        for s in range(args.scenes):
            t = time.process_time()
            scene = generate_scene(lib, s, 0, c, client=client)
            cpu.append(time.process_time() - t)
            kept.append(scene.settle_time)
        return float(np.mean(cpu)), float(np.mean(kept))

    ours, sim_ours = timed(cfg)
    ref, sim_ref = timed(fixed)
    physics.disconnect(client)
    print(f"20-object scene, rest detection: {ours:.2f} s CPU per scene "
          f"({sim_ours:.1f} s simulated); target <= 5 s")
    print(f"20-object scene, fixed 10 s settle (reference): {ref:.2f} s CPU per scene "
          f"({sim_ref:.1f} s simulated)")
    print(f"speed-up of rest detection over the fixed settle: {ref / ours:.2f}x")


if __name__ == "__main__":
    main()
