"""Verbs of the learned baselines: ``train`` and ``predict`` (:mod:`simmees.learning`)."""

from __future__ import annotations

import argparse
import dataclasses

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

    res = predict(args.checkpoints, args.data, args.out, split=args.split, device=args.device,
                  points=args.points, per_frame=args.per_frame)
    counts = ", ".join(f"{k} {v} frames" for k, v in res["frames"].items())
    print(f"submission: {args.out} ({counts}); learned choice: {args.out}/selection.json")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register ``train`` and ``predict`` on the subparsers ``sub``."""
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
    p.set_defaults(func=_cmd_predict)
