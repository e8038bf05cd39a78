"""Evaluation speed: seconds per frame for a top-50 submission, one core.

    python benchmarks/bench_eval.py [--objects 10] [--frames 2] [--data DIR]

Generates (or reuses ``--data``) a small dataset with the demo preset (``--objects`` per pile,
1 scene, 320 × 240 frames, dense candidates), then writes a submission holding, per frame and end
effector, every stored candidate of the visible objects with a random score (a mix of positives
and negatives, ≥ 50 per frame where the scene has them) and evaluates it on one worker three times:
the fast dynamics path with every trial world rebuilt per frame and end effector (the former
evaluator, ``REUSE_TRIAL_WORLDS = False``), the fast path with each scene's worlds kept between
frames (the default; verdicts must be identical) and, as the in-run reference, the full-fidelity
trial path (``dynamics.fast = false``, no freezing, no early stop). Prints
seconds per frame (all four end effectors, analytic checks + dynamics) next to the authors'
quoted > 8.6 s per frame (their suction evaluation, analytic checks only: > 24 h / 10,000 frames).
Target: ≤ 5 s per frame per core.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from simmees.cli import main as cli
from simmees.datasets.format import read_scene, scene_filename
from simmees.datasets.manifest import read_manifest
from simmees.eval import evaluate as evaluate_mod
from simmees.eval.baselines import grasp_rows, suction_rows
from simmees.eval.evaluate import evaluate
from simmees.eval.submission import write_frame

AUTHORS_S_PER_FRAME = 24 * 3600 / 10_000


def make_data(out: Path, objects: int, frames: int) -> None:
    cfg = out.parent / "bench.toml"
    cfg.write_text(f"""preset = "demo"
[scene]
min_objects = {objects}
max_objects = {objects}
[frames]
frames_per_scene = {frames}
[frames.camera]
width = 320
height = 240
[candidates]
grasp_points_per_object = 8
suction_points_per_object = 20
grasp_rotations = 4
grasp_standoffs = 2
""")
    assert cli(["-q", "generate", "--config", str(cfg), "--out", str(out), "--scenes", "1",
                "--workers", "1"]) == 0


def candidates_submission(data: Path, pred: Path, seed: int = 0) -> dict[str, float]:
    """Every candidate of the visible objects, random scores; returns positives share."""
    from simmees.assets.end_effectors import get_end_effector

    rec = read_scene(data / "scenes" / scene_filename(0), frames=False)
    rng = np.random.default_rng(seed)
    share = {}
    for f in range(rec.num_frames):
        vis = rec.instances["instance_id"][rec.frames["visible_pixels"][f] > 0]
        C_inv = np.linalg.inv(rec.frames["cam_pose"][f])
        for name, e in rec.end_effectors.items():
            ee = get_end_effector(name)
            c = e.candidates
            idx = np.flatnonzero(np.isin(c["instance_ids"], vis))
            s = rng.random(len(idx))
            if ee.is_suction:
                rows = suction_rows(s, c["points"][idx] @ C_inv[:3, :3].T + C_inv[:3, 3],
                                    c["normals"][idx] @ C_inv[:3, :3].T)
            else:
                poses = np.einsum("ij,njk->nik", C_inv, c["poses"][idx])
                rows = grasp_rows(s, poses, c["widths"][idx], c["depths"][idx], ee)
            write_frame(pred, name, 0, f, rows)
            share[name] = float(e.label[idx].mean()) if len(idx) else 0.0
    return share


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--frames", type=int, default=2)
    ap.add_argument("--data", help="reuse this dataset folder (1 scene)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    tmp = Path(tempfile.mkdtemp(prefix="bench_eval_"))
    data = Path(args.data) if args.data else tmp / "data"
    if not args.data:
        make_data(data, args.objects, args.frames)
    pred = tmp / "pred"
    share = candidates_submission(data, pred)
    ref = tmp / "data_full"  # same scenes and labels, trials at full fidelity
    shutil.copytree(data, ref)
    man = read_manifest(ref)
    man["config"]["dynamics"]["fast"] = False
    (ref / "manifest.json").write_text(json.dumps(man))
    rows, success = [], {}
    runs = (("fast, worlds rebuilt per frame", data, False),
            ("fast path (labels' config)", data, True),
            ("full fidelity (no freezing)", ref, True))
    evaluate(pred, data, split="all", workers=1, max_frames=1)   # untimed: lazy imports, caches
    for label, d, reuse in runs:
        evaluate_mod.REUSE_TRIAL_WORLDS = reuse
        t = time.process_time()
        w = time.perf_counter()
        res = evaluate(pred, d, split="all", workers=1)
        cpu, wall = time.process_time() - t, time.perf_counter() - w
        n = res["frames_evaluated"]
        trials = sum(1 for r in res["frames"] for x in r["reasons"]
                     if x not in ("analytic", "no_object"))
        preds = sum(len(r["success"]) for r in res["frames"])
        success[label] = [r["success"] for r in res["frames"]]
        rows.append((label, wall / n, cpu / n, preds / n, trials / n,
                     {e: round(v["precision"], 3) for e, v in
                      res["summary"]["per_end_effector"].items()}))
    evaluate_mod.REUSE_TRIAL_WORLDS = True
    same = success[runs[0][0]] == success[runs[1][0]]
    print(f"pile of {args.objects} objects, {n} frames, 4 end effectors; positives share of the "
          f"submission {share}")
    print(f"{'path':<30} {'s/frame wall':>12} {'s/frame CPU':>12} {'preds/frame':>12} "
          f"{'trials/frame':>12}  precision")
    for label, w, c, p, tr, prec in rows:
        print(f"{label:<30} {w:>12.2f} {c:>12.2f} {p:>12.1f} {tr:>12.1f}  {prec}")
    ref_s = "> " + format(AUTHORS_S_PER_FRAME, ".1f")
    print(f"{'authors (suction, analytic only)':<30} {ref_s:>12}")
    print("target: <= 5 s per frame per core")
    print(f"verdicts with reused worlds identical to rebuilt: {same}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
