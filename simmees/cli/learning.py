"""Verbs of the learned baselines: ``train``, ``predict`` and ``select``
(:mod:`simmees.learning`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections import Counter
from pathlib import Path

__all__ = ["add_parsers"]


def _cmd_train(args: argparse.Namespace) -> int:
    from simmees.learning.train import TrainConfig, train

    cfg = TrainConfig(**{f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)
                         if getattr(args, f.name, None) is not None})
    path = train(args.data, args.out, cfg)
    print(f"checkpoint: {path}")
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    from simmees.learning.predict import predict

    cal = json.loads(Path(args.calibration).read_text()) if args.calibration else None
    res = predict(args.checkpoints, args.data, args.out, split=args.split, device=args.device,
                  points=args.points, per_frame=args.per_frame,
                  cloud_check=not args.no_cloud_check, calibration=cal)
    counts = ", ".join(f"{k} {v} frames" for k, v in res["frames"].items())
    print(f"submission: {args.out} ({counts}); learned choice: {args.out}/selection.json")
    return 0


def _cmd_select(args: argparse.Namespace) -> int:
    from simmees._io import write_json_atomic
    from simmees.learning.selection import fit_calibration, select

    cal = fit_calibration(args.calibrate_on)
    sel = select(args.submission, cal)
    out = Path(args.out) if args.out else Path(args.submission) / "selection.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, sel, indent=1)
    cal_path = write_json_atomic(out.with_name("calibration.json"), cal, indent=1)
    counts = Counter(sel.values())
    print(f"selection: {out} ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}); "
          f"calibration: {cal_path}")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register ``train``, ``predict`` and ``select`` on the subparsers ``sub``."""
    p = sub.add_parser("train", help="train the learned per-point baseline of one end effector")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--end-effector", dest="end_effector", required=True,
                   help="the end effector whose labels to learn, e.g. fetch, suction_15mm")
    p.add_argument("--out", required=True, help="run folder (model.pt, config.json)")
    p.add_argument("--split", default="train", help="split to train on (default train)")
    p.add_argument("--minutes", type=float, help="training wall-clock budget (default 15)")
    p.add_argument("--epochs", type=int, help="at most this many epochs (default 40)")
    p.add_argument("--points", type=int, help="points per training cloud (default 2048)")
    p.add_argument("--batch", type=int, help="clouds per batch")
    p.add_argument("--lr", type=float, help="Adam learning rate")
    p.add_argument("--width", type=int, help="per-point feature size (default 64)")
    p.add_argument("--workers", type=int, help="DataLoader workers (default 2)")
    p.add_argument("--threads", type=int, help="torch CPU threads (default 0: every core)")
    p.add_argument("--seed", type=int, help="seed of the weights and the sampling")
    p.add_argument("--features", type=int, choices=(1, 2),
                   help="input features: 2 with local shape (default), 1 without")
    p.add_argument("--lr-decay", dest="lr_decay", type=float,
                   help="cosine learning-rate decay factor over the run (default 10; 1 = off)")
    p.add_argument("--device", default="auto", help="auto (cuda when there is one), cpu, cuda")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("predict", help="checkpoints -> a submission + the learned per-frame "
                       "end-effector choice (selection.json)")
    p.add_argument("checkpoints", nargs="+", help="model.pt files of `simmees train`")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--out", required=True, help="submission folder")
    p.add_argument("--split", default="test", help="split to predict (default test)")
    p.add_argument("--points", type=int,
                   help="points per cloud (default: the checkpoint's training points)")
    p.add_argument("--per-frame", type=int, default=50,
                   help="grasps written per frame and end effector (default 50)")
    p.add_argument("--device", default="auto", help="auto (cuda when there is one), cpu, cuda")
    p.add_argument("--no-cloud-check", action="store_true",
                   help="write each point's most likely grasp or suction contact without "
                        "checking it against what the frame shows (default: parallel jaws "
                        "checked against its cloud, CloudGraspCheck; cups' approach and seal "
                        "against its depth image, DepthSealCheck)")
    p.add_argument("--calibration", help="calibration.json of `simmees select`: the per-frame "
                   "choice compares calibrated top scores")
    p.set_defaults(func=_cmd_predict)

    p = sub.add_parser("select", help="the learned per-frame end-effector choice, calibrated on "
                       "the evaluator's verdicts of another split (simmees.learning.selection)")
    p.add_argument("submission", help="submission folder of `simmees predict` (all end effectors)")
    p.add_argument("--calibrate-on", dest="calibrate_on", required=True,
                   help="results JSON of `simmees evaluate` on a split the networks were not "
                        "trained on (e.g. the val split's predictions)")
    p.add_argument("--out", help="selection JSON (default SUBMISSION/selection.json; "
                   "calibration.json is written beside it)")
    p.set_defaults(func=_cmd_select)
