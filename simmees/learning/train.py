"""``simmees train``: fit :class:`~simmees.learning.models.PointHeads` to one end effector's
dense labels and write a checkpoint with its config.

Data: ``SimGraspDataset`` / ``SimSuctionDataset(data, split, end_effector=..., num_points=...,
transforms=Compose([RandomSE3Vertical(), LocalShape()]))`` (the default workspace crop and dense
labels; :class:`~simmees.learning.features.LocalShape` adds the version-2 input features with
local shape, computed per sample after the augmentation; ``features=1``: the 11 channels of
:func:`~simmees.learning.models.point_features`) through a
``DataLoader(num_workers=workers, collate_fn=collate)``; Adam with a cosine learning-rate decay
(``lr`` → ``lr / lr_decay``) over the run's epochs or minutes. Losses, over the points whose
label is
known (ignore = NaN / −1 never enters a loss): binary cross-entropy of the score logit against
``point_graspness`` (a fraction, as a soft target) or ``point_suctionness`` with the positive
points re-weighted (``pos_weight`` = negatives / positives of the first batches, at most 20);
for the parallel jaws plus cross-entropy of the view / rotation / depth heads on the points with
a best grasp. The checkpoint ``OUT/model.pt`` holds ``state_dict``, ``config`` (the
:class:`TrainConfig`), ``classes`` (head sizes), ``dense`` (the :class:`DenseLabels` used) and
``history`` (loss per epoch), ``pos_weight`` (w: the positives' loss weight, by which
``predict`` calibrates the scores), ``features`` (the input version) and ``format``
(``CHECKPOINT_FORMAT``; a checkpoint without them is format 1 with features 1 and still loads);
``OUT/config.json`` repeats the config.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from simmees._io import write_json_atomic
from simmees.datasets import (
    CUPS,
    GRIPPERS,
    DenseLabels,
    SimGraspDataset,
    SimSuctionDataset,
    collate,
)
from simmees.datasets.transforms import Compose, RandomSE3Vertical
from simmees.learning.features import D_LOCAL, FEATURES_VERSION, LocalShape
from simmees.learning.models import D_IN, PointHeads, point_features

__all__ = ["TrainConfig", "train", "load_checkpoint", "resolve_device", "make_dataset",
           "feature_size", "lr_at", "CHECKPOINT_FORMAT"]

log = logging.getLogger(__name__)
#: version of the checkpoint layout: 2 adds ``features`` (the input version) and ``format``
CHECKPOINT_FORMAT = 2


@dataclass
class TrainConfig:
    """What ``simmees train`` fits (defaults sized for a 2-core CPU)."""

    end_effector: str = "fetch"
    split: str = "train"
    points: int = 2048
    batch: int = 8
    lr: float = 2e-3
    epochs: int = 40
    minutes: float = 15.0
    width: int = 64
    seed: int = 0
    workers: int = 2
    #: torch intra-op threads on the CPU (0 = torch's default: every core)
    threads: int = 0
    device: str = "auto"
    class_weight: float = 0.5
    #: input features: 2 = with local shape (:mod:`simmees.learning.features`), 1 = the
    #: 11 channels of :func:`~simmees.learning.models.point_features` (checkpoints before it)
    features: int = FEATURES_VERSION
    #: the learning rate falls by ``lr_decay`` × over the run (cosine in the elapsed fraction
    #: of the epochs or of the minutes, whichever is further); 1 = constant
    lr_decay: float = 10.0


def resolve_device(device: str) -> torch.device:
    """``auto`` -> cuda when available, else cpu; otherwise ``device`` as given."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def make_dataset(data: str | Path, end_effector: str, split: str, points: int, seed: int = 0,
                 transforms: Any = None, dense: DenseLabels | None = None
                 ) -> SimGraspDataset | SimSuctionDataset:
    """The dataset of ``end_effector`` (a gripper or a cup) with the default crop."""
    kw = dict(num_points=points, seed=seed, transforms=transforms,
              dense_labels=dense if dense is not None else DenseLabels())
    if end_effector in GRIPPERS:
        return SimGraspDataset(data, split, end_effector=end_effector, **kw)
    if end_effector in CUPS:
        return SimSuctionDataset(data, split, end_effector=end_effector, **kw)
    raise ValueError(f"unknown end effector {end_effector!r}; valid: {', '.join(GRIPPERS + CUPS)}")


def _classes(end_effector: str, dense: DenseLabels) -> dict[str, int]:
    if end_effector in CUPS:
        return {}
    return {"view": dense.views, "rotation": dense.rotations, "depth": dense.depths}


def feature_size(version: int) -> int:
    """Input channels of features ``version`` (1: :data:`~simmees.learning.models.D_IN`,
    2: :data:`~simmees.learning.features.D_LOCAL`)."""
    if version not in (1, 2):
        raise ValueError(f"unknown features version {version}; valid: 1, 2")
    return D_IN if version == 1 else D_LOCAL


def _batch_inputs(batch: dict[str, Any], device: torch.device) -> torch.Tensor:
    if "point_features" in batch:
        return batch["point_features"].to(device)
    return point_features(batch["points"].to(device), batch["normals"].to(device),
                          batch["colors"].to(device), batch["cam_pose"].to(device))


def _targets(batch: dict[str, Any], suction: bool, device: torch.device
             ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    score = batch["point_suctionness" if suction else "point_graspness"].to(device)
    cls = {} if suction else {k: batch[f"point_grasp_{k}"].to(device).long()
                              for k in ("view", "rotation", "depth")}
    return score, cls


def lr_at(lr: float, decay: float, done: float) -> float:
    """The learning rate at the elapsed fraction ``done`` ∈ [0, 1] of a run: cosine from ``lr``
    down to ``lr / decay``."""
    f = min(max(done, 0.0), 1.0)
    lo = lr / max(decay, 1.0)
    return lo + (lr - lo) * 0.5 * (1.0 + math.cos(math.pi * f))


def train(data: str | Path, out: str | Path, cfg: TrainConfig) -> Path:
    """Fit ``cfg.end_effector`` on ``data``'s ``cfg.split``; returns the checkpoint path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    device = resolve_device(cfg.device)
    dense = DenseLabels()
    suction = cfg.end_effector in CUPS
    aug = (Compose([RandomSE3Vertical(), LocalShape()]) if cfg.features == 2
           else RandomSE3Vertical())
    ds = make_dataset(data, cfg.end_effector, cfg.split, cfg.points, cfg.seed, aug, dense)
    gen = torch.Generator().manual_seed(cfg.seed)
    loader = DataLoader(ds, batch_size=cfg.batch, shuffle=True, generator=gen,
                        num_workers=cfg.workers, collate_fn=collate,
                        persistent_workers=False)
    classes = _classes(cfg.end_effector, dense)
    model = PointHeads(classes, width=cfg.width, d_in=feature_size(cfg.features)).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    pos_weight: torch.Tensor | None = None
    history: list[float] = []
    t0 = time.perf_counter()
    for epoch in range(cfg.epochs):
        if time.perf_counter() - t0 > 60 * cfg.minutes:
            break
        ds.set_epoch(epoch)
        losses = []
        for batch in loader:
            done = max(epoch / max(cfg.epochs, 1),
                       (time.perf_counter() - t0) / max(60 * cfg.minutes, 1e-9))
            for g in opt.param_groups:
                g["lr"] = lr_at(cfg.lr, cfg.lr_decay, done)
            score_t, cls_t = _targets(batch, suction, device)
            known = torch.isfinite(score_t)
            if not known.any():
                continue
            if pos_weight is None:
                pos = float((score_t[known] > 0.5).sum())
                neg = float(known.sum()) - pos
                pos_weight = torch.tensor(min(20.0, max(1.0, neg / max(pos, 1.0))), device=device)
                log.info("%s: pos_weight %.1f from the first batch", cfg.end_effector,
                         float(pos_weight))
            logits, feats = model(_batch_inputs(batch, device))
            loss = nn.functional.binary_cross_entropy_with_logits(
                logits[known], score_t[known], pos_weight=pos_weight)
            if classes:
                has = cls_t["view"] >= 0
                if has.any():
                    out_cls = model.classify(feats[has])
                    for k, lg in out_cls.items():
                        loss = loss + cfg.class_weight * nn.functional.cross_entropy(
                            lg, cls_t[k][has])
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.item()))
        history.append(float(np.mean(losses)) if losses else float("nan"))
        log.info("%s epoch %d: loss %.4f (%.0f s)", cfg.end_effector, epoch, history[-1],
                 time.perf_counter() - t0)
    ckpt = {"state_dict": {k: v.cpu() for k, v in model.state_dict().items()},
            "config": dataclasses.asdict(cfg), "classes": classes,
            "dense": dataclasses.asdict(dense), "history": history,
            "pos_weight": float(pos_weight) if pos_weight is not None else 1.0,
            "features": cfg.features, "format": CHECKPOINT_FORMAT,
            "seconds": time.perf_counter() - t0}
    path = out / "model.pt"
    torch.save(ckpt, path)
    write_json_atomic(out / "config.json", ckpt["config"], indent=2)
    return path


def load_checkpoint(path: str | Path, device: str = "auto"
                    ) -> tuple[PointHeads, dict[str, Any]]:
    """(the model in eval mode on ``device``, the checkpoint dict) from ``simmees train``.

    Read with ``torch.load(weights_only=True)``: a checkpoint is tensors and plain values, so
    loading one (a downloaded or submitted file) cannot run code; a file holding anything else
    raises ``ValueError``."""
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}; `simmees train` writes DIR/model.pt")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path}: not a simmees checkpoint of tensors and plain values, so "
                         f"it is not loaded ({first}); `simmees train` writes ones that load"
                         ) from None
    if not isinstance(ckpt, dict) or not {"state_dict", "config", "classes"} <= set(ckpt):
        raise ValueError(f"{path}: not a simmees checkpoint (expected a dict with state_dict, "
                         f"config and classes); `simmees train` writes one")
    ckpt.setdefault("features", int(ckpt["config"].get("features", 1)))  # format 1: version 1
    model = PointHeads(ckpt["classes"], width=int(ckpt["config"]["width"]),
                       d_in=feature_size(int(ckpt["features"])))
    model.load_state_dict(ckpt["state_dict"])
    return model.to(resolve_device(device)).eval(), ckpt
