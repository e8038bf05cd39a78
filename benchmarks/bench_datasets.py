"""Loader speed: SimGraspDataset samples/s at 20,000 points with 0 and 2 DataLoader workers, and
the raw h5py read rate of the same bytes (same samples, no processing) measured in the same run.

    python benchmarks/bench_datasets.py [--root DIR] [--samples 400] [--points 20000]

Without ``--root`` a 2-scene demo dataset (640 x 480 frames) is generated into a temp folder
first. Targets (issue 7): >= 300 samples/s with 2 workers and >= 50 % of the raw read rate.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import h5py
import torch
from torch.utils.data import DataLoader, RandomSampler

from simmees.datasets import SimGraspDataset, collate
from simmees.datasets.format import scene_filename


def raw_read(ds: SimGraspDataset, indices: list[int]) -> tuple[float, float]:
    """Samples/s and MB/s reading, with h5py only, the datasets a sample reads."""
    files: dict[int, h5py.File] = {}
    nbytes = 0
    base = f"end_effectors/{ds.gripper}"
    t0 = time.perf_counter()
    for i in indices:
        scene, frame = ds.locate(i)
        f = files.get(scene)
        if f is None:
            f = files[scene] = h5py.File(ds.root / "scenes" / scene_filename(scene), "r")
        for key in ("depth", "instance_mask", "rgb", "K", "cam_pose", "visible_pixels"):
            nbytes += f[f"frames/{key}"][frame].nbytes
        for key in ("poses", "widths", "depths", "instance_ids"):
            nbytes += f[f"{base}/candidates/{key}"][()].nbytes
        nbytes += f[f"{base}/label"][()].nbytes
        for ds_ in f[f"{base}/stages"].values():
            nbytes += ds_[()].nbytes
    dt = time.perf_counter() - t0
    for f in files.values():
        f.close()
    return len(indices) / dt, nbytes / dt / 1e6


def loader_rate(ds: SimGraspDataset, n: int, workers: int, batch: int) -> float:
    sampler = RandomSampler(ds, replacement=True, num_samples=n,
                            generator=torch.Generator().manual_seed(0))
    loader = DataLoader(ds, batch_size=batch, sampler=sampler, collate_fn=collate,
                        num_workers=workers, persistent_workers=False,
                        prefetch_factor=4 if workers else None)
    it = iter(loader)
    next(it)  # start-up (worker spawn, first file opens) is not the steady rate
    t0 = time.perf_counter()
    count = 0
    for b in it:
        count += len(b["meta"])
    return count / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", help="dataset folder (default: generate a demo one)")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--batch", type=int, default=8)
    args = ap.parse_args()
    root = args.root
    if root is None:
        from simmees.cli import main as cli

        root = str(Path(tempfile.mkdtemp()) / "demo")
        assert cli(["-q", "generate", "--preset", "demo", "--out", root, "--scenes", "2",
                    "--workers", "2"]) == 0
    ds = SimGraspDataset(root, split="train", gripper="fetch", num_points=args.points)
    s = ds[0]
    h, w = s["point_pixel"].max(axis=0) + 1
    print(f"{ds!r}\n  cores: {os.cpu_count()}, torch threads {torch.get_num_threads()}, "
          f"image >= {w}x{h}, {len(s['grasp_poses'])} grasps in sample 0")
    idx = torch.randint(len(ds), (args.samples,), generator=torch.Generator().manual_seed(1))
    indices = idx.tolist()
    raw_read(ds, indices[:20])  # warm the page cache like the loaders get
    raw, mbs = raw_read(ds, indices)
    rates = {w: loader_rate(ds, args.samples, w, args.batch) for w in (0, 2)}
    print(f"  raw h5py read of the same bytes: {raw:8.1f} samples/s ({mbs:.0f} MB/s)")
    for w, r in rates.items():
        print(f"  DataLoader num_workers={w}:        {r:8.1f} samples/s "
              f"({100 * r / raw:.0f} % of raw)")
    ok = rates[2] >= 300 and rates[2] >= 0.5 * raw
    print(f"  targets (>= 300 samples/s and >= 50 % of raw with 2 workers): "
          f"{'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
