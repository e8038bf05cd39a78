"""A first learned suction baseline: a PointNet-style per-point network on the CPU.

    python examples/train_suction.py --data DATA --out runs/pointnet [--minutes 10] [--evaluate]

1. trains on ``SimSuctionDataset(DATA, "train", point_labels=True)`` through a
   ``DataLoader(num_workers=2, collate_fn=collate)``: per point, will a 1.5 cm cup placed there
   (along the point's normal) succeed? Inputs per point: position relative to the cloud centre,
   normal (camera frame), height above the ground (through ``cam_pose``), colour. The network is a
   shared MLP, a max-pooled global feature, and a per-point head on [point feature, global];
   loss = binary cross-entropy with the positive class re-weighted;
2. writes a submission in the evaluator's format (``docs/evaluation.md``) for the held-out split
   (default ``test``): the best-scored points of each frame, off the ground, suction along the
   outward normal;
3. with ``--evaluate``: runs ``simmees evaluate`` on it (and on the ``random`` baseline with
   ``--compare-random``) and prints the leaderboard.
"""

from __future__ import annotations

import argparse
import logging
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from simmees.datasets import SimSuctionDataset, collate
from simmees.eval.baselines import suction_rows
from simmees.eval.submission import write_frame

log = logging.getLogger("train_suction")
GROUND_Z = 0.004  # m: points this low are the ground, never submitted (as the baselines do)


def point_features(batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, N, 10) per-point inputs and (B, N) world heights from a collated batch."""
    pts = batch["points"].float()                      # (B, N, 3) camera frame
    nrm = batch["normals"].float()
    col = batch["colors"].float()
    cam = batch["cam_pose"].float()                    # (B, 4, 4) T_world_camera
    z = torch.einsum("bj,bnj->bn", cam[:, 2, :3], pts) + cam[:, 2, 3][:, None]
    rel = pts - pts.mean(dim=1, keepdim=True)
    return torch.cat([rel, nrm, z[..., None], col], dim=-1), z


class PointNetSeg(nn.Module):
    """Shared per-point MLP → max-pooled global feature → per-point logit."""

    def __init__(self, d_in: int = 10, width: int = 64) -> None:
        super().__init__()
        self.local = nn.Sequential(nn.Linear(d_in, width), nn.ReLU(), nn.Linear(width, width),
                                   nn.ReLU())
        self.globl = nn.Sequential(nn.Linear(width, 2 * width), nn.ReLU(),
                                   nn.Linear(2 * width, 2 * width))
        self.head = nn.Sequential(nn.Linear(3 * width, width), nn.ReLU(), nn.Linear(width, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.local(x)                               # (B, N, w)
        g = self.globl(f).max(dim=1, keepdim=True).values.expand(-1, x.shape[1], -1)
        return self.head(torch.cat([f, g], dim=-1)).squeeze(-1)


def train(args: argparse.Namespace) -> PointNetSeg:
    torch.manual_seed(args.seed)
    ds = SimSuctionDataset(args.data, split="train", cup=args.cup, num_points=args.points,
                           point_labels=True, seed=args.seed)
    loader = DataLoader(ds, batch_size=args.batch, shuffle=True, num_workers=2,
                        collate_fn=collate, persistent_workers=False)
    model = PointNetSeg()
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    pos, tot = 0, 0
    for i in range(min(len(ds), 16)):
        lab = ds[i]["point_label"]
        pos, tot = pos + int((lab == 1).sum()), tot + len(lab)
    pos_weight = torch.tensor(min(50.0, (tot - pos) / max(pos, 1)))
    log.info("%d training frames, positive points %.2f %%, pos_weight %.1f", len(ds),
             100 * pos / max(tot, 1), float(pos_weight))
    t0, epoch = time.perf_counter(), 0
    while epoch < args.epochs and time.perf_counter() - t0 < 60 * args.minutes:
        ds.set_epoch(epoch)
        losses = []
        for batch in loader:
            x, _ = point_features(batch)
            y = (batch["point_label"] == 1).float()
            loss = nn.functional.binary_cross_entropy_with_logits(model(x), y,
                                                                  pos_weight=pos_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss))
        log.info("epoch %d: loss %.4f (%.0f s)", epoch, float(np.mean(losses)),
                 time.perf_counter() - t0)
        epoch += 1
    return model


@torch.no_grad()
def predict(model: PointNetSeg, args: argparse.Namespace, out: Path) -> int:
    """Write the submission for ``args.split``; returns the number of frames written."""
    model.eval()
    ds = SimSuctionDataset(args.data, split=args.split, cup=args.cup,
                           num_points=args.eval_points, seed=args.seed)
    for i in range(len(ds)):
        s = collate([ds[i]])
        x, z = point_features(s)
        score = torch.sigmoid(model(x))[0].numpy()
        keep = np.flatnonzero(z[0].numpy() > GROUND_Z)
        keep = keep[np.argsort(-score[keep])][: args.per_frame]
        pts, nrm = s["points"][0].numpy()[keep], s["normals"][0].numpy()[keep]
        m = ds.meta(i)
        write_frame(out, args.cup, m["scene_id"], m["frame_id"],
                    suction_rows(score[keep], pts, nrm))
    return len(ds)


def _simmees(*argv: str) -> None:
    cmd = [sys.executable, "-m", "simmees.cli", "-q", *argv]
    log.info("$ %s", " ".join(cmd[2:]))
    subprocess.run(cmd, check=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="dataset folder with suction labels")
    p.add_argument("--out", default="runs/pointnet_suction", help="run folder")
    p.add_argument("--cup", default="suction_15mm")
    p.add_argument("--split", default="test", help="held-out split to predict (default test)")
    p.add_argument("--points", type=int, default=2048, help="points per training cloud")
    p.add_argument("--eval-points", type=int, default=8192, help="points per predicted cloud")
    p.add_argument("--per-frame", type=int, default=200, help="rows written per frame")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--epochs", type=int, default=40)
    p.add_argument("--minutes", type=float, default=10.0, help="training wall-clock budget")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--evaluate", action="store_true", help="run simmees evaluate afterwards")
    p.add_argument("--compare-random", action="store_true",
                   help="also write and evaluate the random baseline")
    p.add_argument("--workers", type=int, default=2, help="evaluate's worker processes")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    model = train(args)
    torch.save(model.state_dict(), out / "model.pt")
    log.info("trained in %.0f s", time.perf_counter() - t0)
    n = predict(model, args, out / "submission")
    log.info("wrote %d frames to %s", n, out / "submission")
    if args.evaluate:
        results = [out / "pointnet.json"]
        _simmees("evaluate", str(out / "submission"), "--data", args.data, "--split",
                 args.split, "--out", str(results[0]), "--method", "pointnet",
                 "--workers", str(args.workers))
        if args.compare_random:
            _simmees("baseline", "random", "--data", args.data, "--split", args.split,
                     "--end-effectors", args.cup, "--out", str(out / "random"))
            results.append(out / "random.json")
            _simmees("evaluate", str(out / "random"), "--data", args.data, "--split",
                     args.split, "--out", str(results[1]), "--method", "random",
                     "--workers", str(args.workers))
        _simmees("leaderboard", *map(str, results), "--out", str(out / "leaderboard.md"))
        print((out / "leaderboard.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
