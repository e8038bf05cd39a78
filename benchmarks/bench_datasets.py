"""Loader speed: SimGraspDataset samples/s at 20,000 points with 0 and 2 DataLoader workers, and
the raw h5py read rate of the same bytes (same samples, no processing) measured in the same run.

    python benchmarks/bench_datasets.py [--root DIR] [--samples 400] [--points 20000]

Without ``--root`` a 2-scene demo dataset (640 x 480 frames) is generated into a temp folder
first. The dataset is as a user gets it: the default workspace crop and dense labels on
(``--plain``: ``crop=None, dense_labels=None``). Targets (issue 14): with 2 workers >= 300
samples/s and >= 25 % of the raw read rate with the datasets opened once (issue 7's target,
>= 50 % of the raw read that opens each dataset by path, is printed too).

``--epochs`` measures instead what a training run meets on a real dataset: whole shuffled
epochs over the split with 2 workers (start-up included), fresh workers every epoch (the
DataLoader default, and ``simmees train``'s) and persistent ones. The repeated-sample figures
above revisit a few frames whose per-scene tables every worker has cached; an epoch visits each
frame once, so those tables (file opens, label arrays, crop and dense-label tables) are built
again in each fresh worker.

The raw read is measured two ways on the same samples: as the issue defined it (h5py opens each
dataset by path for every read, as a naive reader does; the opens cost about ten times the
bytes) and with the datasets opened once per file (the bytes alone: decompression and copies).
The target is judged against the first; the second is printed for reference. The machine's
load average is printed before and after (a busy machine lowers every figure), and the CPU time
per sample (main process + workers, the workers' start-up included) with each rate.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

import h5py
import torch
from torch.utils.data import DataLoader, RandomSampler

from simmees.datasets import SimGraspDataset, collate
from simmees.datasets.format import scene_filename


def _label_paths(f: h5py.File, gripper: str) -> list[str]:
    base = f"end_effectors/{gripper}"
    return ([f"{base}/candidates/{k}" for k in ("poses", "widths", "depths", "instance_ids")]
            + [f"{base}/label"] + [f"{base}/stages/{k}" for k in f[f"{base}/stages"]])


_FRAME_KEYS = ("depth", "instance_mask", "rgb", "K", "cam_pose", "visible_pixels")


def raw_read(ds: SimGraspDataset, indices: list[int], open_once: bool = False
             ) -> tuple[float, float]:
    """Samples/s and MB/s reading, with h5py only, the datasets a sample reads: by path for
    every read (``open_once=False``, the issue's definition) or from dataset handles opened once
    per file."""
    files: dict[int, h5py.File] = {}
    handles: dict[int, tuple[list[h5py.Dataset], list[h5py.Dataset]]] = {}
    nbytes = 0
    base = f"end_effectors/{ds.gripper}"
    t0 = time.perf_counter()
    for i in indices:
        scene, frame = ds.locate(i)
        f = files.get(scene)
        if f is None:
            f = files[scene] = h5py.File(ds.root / "scenes" / scene_filename(scene), "r")
            if open_once:
                handles[scene] = ([f[f"frames/{k}"] for k in _FRAME_KEYS],
                                  [f[p] for p in _label_paths(f, ds.gripper)])
        if open_once:
            per_frame, whole = handles[scene]
            for d in per_frame:
                nbytes += d[frame].nbytes
            for d in whole:
                nbytes += d[()].nbytes
            continue
        for key in _FRAME_KEYS:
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


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def loader_rate(ds: SimGraspDataset, n: int, workers: int, batch: int) -> tuple[float, float]:
    """Steady samples/s (after the first batch) and CPU ms per sample (main + workers)."""
    sampler = RandomSampler(ds, replacement=True, num_samples=n,
                            generator=torch.Generator().manual_seed(0))
    loader = DataLoader(ds, batch_size=batch, sampler=sampler, collate_fn=collate,
                        num_workers=workers, persistent_workers=False,
                        prefetch_factor=4 if workers else None)
    cpu0 = time.process_time() + _cpu_children()
    it = iter(loader)
    first = len(next(it)["meta"])  # start-up (worker spawn, first file opens) is not the rate
    t0 = time.perf_counter()
    count = 0
    for b in it:
        count += len(b["meta"])
    rate = count / (time.perf_counter() - t0)
    del it  # the workers exit, so their CPU time is counted
    cpu = time.process_time() + _cpu_children() - cpu0
    return rate, 1e3 * cpu / (count + first)


def epoch_rates(ds: SimGraspDataset, epochs: int, batch: int) -> None:
    """Print samples/s of ``epochs`` shuffled epochs with 2 workers, fresh and persistent."""
    for persistent in (False, True):
        loader = DataLoader(ds, batch_size=batch, shuffle=True, collate_fn=collate,
                            num_workers=2, persistent_workers=persistent,
                            generator=torch.Generator().manual_seed(0))
        for e in range(epochs):
            t0 = time.perf_counter()
            n = sum(len(b["meta"]) for b in loader)
            print(f"  epoch {e} ({'persistent' if persistent else 'fresh'} workers): {n} samples, "
                  f"{n / (time.perf_counter() - t0):8.1f} samples/s (start-up included)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", help="dataset folder (default: generate a demo one)")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--plain", action="store_true", help="crop=None, dense_labels=None")
    ap.add_argument("--epochs", type=int, default=0,
                    help="instead: time this many whole shuffled epochs over the split")
    args = ap.parse_args()
    root = args.root
    if root is None:
        from simmees.cli import main as cli

        root = str(Path(tempfile.mkdtemp()) / "demo")
        assert cli(["-q", "generate", "--preset", "demo", "--out", root, "--scenes", "2",
                    "--workers", "2"]) == 0
    extra = dict(crop=None, dense_labels=None) if args.plain else {}
    ds = SimGraspDataset(root, split="train", end_effector="fetch", num_points=args.points,
                         **extra)
    s = ds[0]
    h, w = s["point_pixel"].max(axis=0) + 1
    print(f"{ds!r}\n  cores: {os.cpu_count()}, torch threads {torch.get_num_threads()}, "
          f"image >= {w}x{h}, {len(s['grasp_poses'])} grasps in sample 0")
    if args.epochs:
        load0 = os.getloadavg()
        epoch_rates(ds, args.epochs, args.batch)
        print(f"  load average (1 min) {load0[0]:.2f} before, {os.getloadavg()[0]:.2f} after")
        return
    idx = torch.randint(len(ds), (args.samples,), generator=torch.Generator().manual_seed(1))
    indices = idx.tolist()
    load0 = os.getloadavg()
    raw_read(ds, indices[:20])  # warm the page cache like the loaders get
    raw, mbs = raw_read(ds, indices)
    raw_open, mbs_open = raw_read(ds, indices, open_once=True)
    rates = {w: loader_rate(ds, args.samples, w, args.batch) for w in (0, 2)}
    load1 = os.getloadavg()
    print(f"  load average (1 min) {load0[0]:.2f} before, {load1[0]:.2f} after")
    print(f"  raw h5py read of the same bytes: {raw:8.1f} samples/s ({mbs:.0f} MB/s)")
    print(f"  raw, datasets opened once:       {raw_open:8.1f} samples/s ({mbs_open:.0f} MB/s)")
    for w, (r, cpu) in rates.items():
        print(f"  DataLoader num_workers={w}:        {r:8.1f} samples/s "
              f"({100 * r / raw:.0f} % of raw, {100 * r / raw_open:.0f} % of opened once; "
              f"{cpu:.2f} ms CPU/sample)")
    r2 = rates[2][0]
    ok = r2 >= 300 and r2 >= 0.25 * raw_open
    print(f"  targets (2 workers: >= 300 samples/s and >= 25 % of raw opened once): "
          f"{'met' if ok else 'NOT met'}; issue 7's >= 50 % of raw by path: "
          f"{'met' if r2 >= 0.5 * raw else 'NOT met'}")


if __name__ == "__main__":
    main()
