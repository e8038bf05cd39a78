"""Verbs that make data: ``demo``, ``generate`` (resumable, sharded, Ray), ``merge``, ``scenes``."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

from simmees._io import write_json_atomic
from simmees.cli.common import (
    CliError,
    load_cfg,
    run_options,
    worker_options,
)

log = logging.getLogger("simmees")


def cmd_scenes(args: argparse.Namespace) -> int:
    """Drop and settle scenes; one JSON per scene, written atomically, finished ones skipped."""
    from simmees.generation.run.scenes_only import settle_scenes

    t = time.perf_counter()
    scenes, skipped = settle_scenes(load_cfg(args), args.out, force=args.force,
                                    progress=not args.quiet)
    _print_scene_summary(scenes, skipped, time.perf_counter() - t, Path(args.out))
    return 0


def _print_scene_summary(scenes, skipped: int, seconds: float, out: Path) -> None:
    import numpy as np

    kept = [s.num_instances for s in scenes]
    levels = np.bincount([i.level for s in scenes for i in s.instances], minlength=4)[1:]
    masses = [i.mass for s in scenes for i in s.instances]
    removed = sum(len(s.removed) for s in scenes)
    print(f"{len(scenes)} scenes in {out} ({skipped} already done), {seconds:.1f} s")
    if scenes:
        print(f"  objects per scene: min {min(kept)}, mean {np.mean(kept):.1f}, max {max(kept)};"
              f" {removed} removed while settling")
        print(f"  objects by level 1/2/3: {levels[0]}/{levels[1]}/{levels[2]}; "
              f"mass median {np.median(masses):.3f} kg")


def cmd_demo(args: argparse.Namespace) -> int:
    """The full pipeline on the built-in objects with the demo preset (all four end effectors,
    ablations on), then its statistics."""
    args.preset = "demo"
    args.config = None
    args.seed = None
    args.scenes = None
    args.frames = None
    args.end_effectors = None
    args.ablations = True
    rc = cmd_generate(args)
    if rc == 0:
        from simmees.datasets.stats import collect_stats, format_table

        print(format_table(collect_stats(args.out)))
        rc = _demo_leaderboard(args)
    return rc


#: the methods `simmees demo` scores, best expected first (its leaderboard separates them);
#: ``learned`` = the shipped pre-trained checkpoints (:mod:`simmees.learning.pretrained`),
#: left out with a note when torch is not installed
DEMO_BASELINES: tuple[str, ...] = ("oracle", "learned", "heuristic", "random")
#: the frames the demo scores: every split — no method is trained on the demo data (the
#: checkpoints come from another dataset), and its test split alone is one scene
DEMO_SPLIT = "all"


def _demo_learned(out: Path, pred: Path) -> Path | None:
    """Predict every frame of the demo data (``DEMO_SPLIT``) with the shipped checkpoints into
    ``pred``; returns the learned end-effector choice (``selection.json``), or None when torch
    or the checkpoints are missing."""
    try:
        from simmees.learning.predict import predict
        from simmees.learning.pretrained import pretrained_checkpoints
    except ImportError as exc:  # the generate profile has no torch
        log.warning("demo: no learned baseline (%s); install 'simmees[train]'", exc)
        return None
    ckpts = pretrained_checkpoints()
    if not ckpts:
        log.warning("demo: no pre-trained checkpoint shipped; no learned baseline")
        return None
    selection: dict[str, str] = {}
    for split in ("train", "val", "test"):  # the Datasets read one split at a time
        selection.update(predict(ckpts, out, pred, split=split, device="cpu")["selection"])
    path = pred / "selection.json"
    write_json_atomic(path, dict(sorted(selection.items())), indent=1)
    return path


def _demo_leaderboard(args: argparse.Namespace) -> int:
    """The demo's last step: the oracle (the dataset's own positive labels, the ceiling), the
    learned baseline (pre-trained checkpoints shipped in the package), the heuristic and the
    random baselines on every frame (``DEMO_SPLIT``), evaluated side by side."""
    from simmees.eval.baselines import write_baseline
    from simmees.eval.evaluate import evaluate
    from simmees.eval.leaderboard import render

    out = Path(args.out)
    results = []
    for name in DEMO_BASELINES:
        pred = out / "baselines" / name
        selection = None
        if name == "learned":
            sel = _demo_learned(out, pred)
            if sel is None:
                continue
            selection = json.loads(sel.read_text())
        else:
            write_baseline(name, out, pred, split=DEMO_SPLIT)
        results.append(evaluate(pred, out, split=DEMO_SPLIT,
                                out=out / "results" / f"{name}.json",
                                workers=args.workers or os.cpu_count() or 1, method=name,
                                selection=selection, progress=not args.quiet))
    print(render(results, "md"))
    return 0


def _generate_cfg(args: argparse.Namespace):
    from simmees.generation.run.driver import validate_config

    cfg = load_cfg(args)
    if getattr(args, "frames", None) is not None:
        if args.frames < 0:
            raise CliError(f"--frames must be >= 0, got {args.frames}")
        cfg.frames.frames_per_scene = args.frames
    if getattr(args, "end_effectors", None):
        cfg.end_effectors = [e.strip() for e in args.end_effectors.split(",") if e.strip()]
    if getattr(args, "ablations", False):
        cfg.ablations = True
    validate_config(cfg)
    return cfg


def cmd_generate(args: argparse.Namespace) -> int:
    """Generate (or resume) a dataset: one HDF5 file per scene, manifest, splits."""
    from simmees.generation.run.driver import generate

    cfg = _generate_cfg(args)
    s = generate(cfg, args.out, workers=args.workers, force=args.force,
                 progress=not args.quiet, shard_index=getattr(args, "shard_index", None),
                 num_shards=getattr(args, "num_shards", None),
                 backend=getattr(args, "backend", "local"),
                 ray_address=getattr(args, "ray_address", None))
    shard = (f" (shard {args.shard_index} of {args.num_shards}; merge with `simmees merge "
             f"{s.out}`)" if getattr(args, "num_shards", None) is not None else "")
    print(f"{s.scenes} scenes in {s.out}{shard} ({s.generated} generated, {s.skipped} already "
          f"done, {len(s.failed)} failed), {s.frames} frames, {s.seconds:.1f} s")
    if s.scene_seconds:
        print(f"  {sum(s.scene_seconds) / len(s.scene_seconds):.1f} s of compute per generated "
              "scene")
    for name in cfg.end_effectors:
        print(f"  {name:<14} {s.candidates.get(name, 0):>8} candidates "
              f"{s.positives.get(name, 0):>7} positives")
    for sid, err in sorted(s.failed.items()):
        print(f"  scene {sid} failed: {err}", file=sys.stderr)
    return 1 if s.failed else 0


def cmd_merge(args: argparse.Namespace) -> int:
    """Fold shard manifests into manifest.json + splits (then verify with `simmees verify`)."""
    from simmees.generation.run.shards import merge_shards

    if not Path(args.dir).is_dir():
        raise CliError(f"{args.dir} is not a dataset folder")
    rep = merge_shards(args.dir)
    for p in rep.problems:
        print(f"PROBLEM {p}")
    print(f"merged shard(s) {', '.join(map(str, rep.shards))} of {rep.num_shards} into "
          f"{Path(args.dir) / 'manifest.json'}: {rep.complete}/{rep.scenes} scenes complete")
    return 0 if rep.ok else 1


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add this module's verbs to the ``simmees`` parser."""
    p = sub.add_parser(
        "demo", help="the main job: generate the demo dataset, print its stats, score baselines")
    p.add_argument("--out", default="demo_data", help="output folder (default demo_data)")
    p.add_argument("--force", action="store_true",
                   help="regenerate a folder made with another config")
    worker_options(p)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("generate", help="generate a dataset (resumable): HDF5 per scene")
    run_options(p)
    worker_options(p)
    p.add_argument("--frames", type=int, help="frames per scene")
    p.add_argument("--end-effectors", help="comma-separated, e.g. fetch,suction_15mm")
    p.add_argument("--ablations", action="store_true",
                   help="also the Dex-Net seal, primitive gripper and single-object dynamics")
    p.add_argument("--shard-index", type=int, help="only scene ids i with i %% N == I "
                   "(with --num-shards N); writes manifest.shard-I-of-N.json")
    p.add_argument("--num-shards", type=int, help="number of shards (see `simmees merge`)")
    p.add_argument("--backend", default="local", choices=("local", "ray"),
                   help="local process pool (default) or Ray (pip install 'simmees[ray]')")
    p.add_argument("--ray-address", help="an existing Ray cluster (default: a local instance)")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("merge", help="fold shard manifests into manifest.json + splits")
    p.add_argument("dir", help="dataset folder holding manifest.shard-I-of-N.json files")
    p.set_defaults(func=cmd_merge)

    p = sub.add_parser("scenes", help="drop and settle cluttered scenes")
    run_options(p)
    p.set_defaults(func=cmd_scenes)
