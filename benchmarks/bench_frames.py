"""Frames/s of 640x480 RGB-D + masks on a 20-object scene: EGL and TinyRenderer, 1 and 2 workers.

    /tmp/probe/bin/python benchmarks/bench_frames.py [--frames 12]

Uses ``ObjectLibrary.builtin()`` + ``generate_scene`` when available, else 20 hand-placed
primitives. Workers are spawned processes, each with its own pybullet client; prints figures only.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path


def _scene():
    try:
        from simmees.assets.library import ObjectLibrary
        from simmees.config import SceneConfig
        from simmees.generation.scene import generate_scene

        lib = ObjectLibrary.builtin()
        cfg = SceneConfig(min_objects=20, max_objects=20)
        return generate_scene(lib, 0, 0, cfg), lib, "builtin"
    except Exception:  # library/decomposition not available yet
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from test_frames import hand_scene

        return (*hand_scene(20, seed=0), "hand-placed primitives")


def _work(args):
    renderer, n, seed = args
    import numpy as np

    from simmees.config import FrameConfig
    from simmees.generation.frames import render_frames

    scene, lib, _ = _scene()
    cfg = FrameConfig()
    cfg.viewpoint.rho_range = (0.5, 1.5)
    render_frames(scene, lib, cfg, np.random.default_rng(seed), num_frames=1, renderer=renderer)
    t = time.perf_counter()
    f = render_frames(scene, lib, cfg, np.random.default_rng(seed), num_frames=n,
                      renderer=renderer)
    return f.renderer, n, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=12, help="frames per worker")
    a = ap.parse_args()
    _, _, kind = _scene()
    print(f"scene: 20 objects ({kind}), 640x480, rho in [0.5, 1.5] m")
    ctx = mp.get_context("spawn")
    for renderer in ("egl", "tiny"):
        for workers in (1, 2):
            with ctx.Pool(workers) as pool:
                t0 = time.perf_counter()
                res = pool.map(_work, [(renderer, a.frames, s) for s in range(workers)])
                wall = time.perf_counter() - t0
            got = {r[0] for r in res}
            total = sum(r[1] for r in res)
            busy = max(r[2] for r in res)
            print(f"{renderer:5s} (got {','.join(sorted(got))}) workers={workers}: "
                  f"{total / busy:6.1f} frames/s rendering ({total} frames, {wall:.1f} s wall "
                  "incl. start-up)")


if __name__ == "__main__":
    main()
