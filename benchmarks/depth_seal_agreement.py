"""How well the predictors' depth seal check stands in for the dataset's mesh checks.

    python benchmarks/depth_seal_agreement.py --data DIR [--split val] [--max-jump F]

For every frame of the split and each cup: the stored candidates whose contact point lies on
the seen surface (within 3 mm of the depth image's return at its pixel, normal facing the
camera) are checked by :class:`simmees.learning.seal_check.DepthSealCheck` on that frame's depth
image, and its verdicts are set against the stored mesh verdicts (``stages/approach`` and
``stages/seal`` both 1) and labels. Prints, per cup: candidates looked at, mesh passes, depth
passes, the share of depth passes the mesh checks pass (precision), the share of mesh passes
it keeps (recall), the labelled successes among its passes against their base rate, and the
seconds per frame.
"""

from __future__ import annotations

import argparse
import time

import h5py
import numpy as np

from simmees.config import config_from_manifest
from simmees.datasets import CUPS, SimMEESFrames
from simmees.datasets.format import scene_filename
from simmees.learning.seal_check import DepthSealCheck
from simmees.pinhole import project, rigid_inverse


def seen_candidates(points: np.ndarray, normals: np.ndarray, depth: np.ndarray, K: np.ndarray,
                    cam_pose: np.ndarray, tol: float = 0.003
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mask (N,), camera-frame points, normals) of world candidates on the seen surface."""
    T = rigid_inverse(cam_pose)
    p = points @ T[:3, :3].T + T[:3, 3]
    n = normals @ T[:3, :3].T
    uv, z = project(points, K, cam_pose)
    h, w = depth.shape
    inside = (z > 0) & np.all(np.isfinite(uv), axis=1)
    u = np.round(np.where(inside, uv[:, 0], -1)).astype(int)
    v = np.round(np.where(inside, uv[:, 1], -1)).astype(int)
    inside &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
    seen = np.zeros(len(p), bool)
    seen[inside] = np.abs(depth[v[inside], u[inside]] - z[inside]) < tol
    seen &= np.einsum("ij,ij->i", n, p) < 0
    return seen, p, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="dataset folder")
    ap.add_argument("--split", default="val", help="split (default val)")
    ap.add_argument("--max-jump", type=float, default=None,
                    help="leave depth steps larger than this fraction open (default: bridged)")
    args = ap.parse_args()
    frames = SimMEESFrames(args.data, args.split, keys=("depth", "K", "cam_pose"))
    cups = [c for c in CUPS if c in frames.available_end_effectors]
    made_with = config_from_manifest(frames.config)   # the dataset's own seal and approach
    tally = {c: np.zeros(6, np.int64) for c in cups}   # seen, mesh, depth, both, label, depth∧label
    seconds = {c: 0.0 for c in cups}
    files: dict[int, h5py.File] = {}
    for i in range(len(frames)):
        scene, _ = frames.locate(i)
        fr = frames[i]
        f = files.get(scene) or files.setdefault(
            scene, h5py.File(frames.root / "scenes" / scene_filename(scene), "r"))
        for cup in cups:
            base = f"end_effectors/{cup}"
            seen, p, n = seen_candidates(f[f"{base}/candidates/points"][()],
                                         f[f"{base}/candidates/normals"][()], fr["depth"],
                                         fr["K"], fr["cam_pose"])
            mesh = ((f[f"{base}/stages/approach"][()] == 1)
                    & (f[f"{base}/stages/seal"][()] == 1))[seen]
            label = (f[f"{base}/label"][()] == 1)[seen]
            t0 = time.perf_counter()
            check = DepthSealCheck(cup, fr["depth"], fr["K"], fr["cam_pose"],
                                   seal=made_with.seal, max_jump=args.max_jump,
                                   tolerance=made_with.collision.tolerance)
            ok = check.check(p[seen], n[seen])
            seconds[cup] += time.perf_counter() - t0
            tally[cup] += [seen.sum(), mesh.sum(), ok.sum(), (ok & mesh).sum(), label.sum(),
                           (ok & label).sum()]
    for f in files.values():
        f.close()
    print(f"{frames.root}, split {args.split}: {len(frames)} frames, max_jump {args.max_jump}")
    for cup, (n_seen, mesh, depth, both, label, hit) in tally.items():
        print(f"  {cup}: {n_seen} candidates on the seen surface; mesh checks pass {mesh} "
              f"({100 * mesh / max(n_seen, 1):.1f} %), depth check {depth}; of its passes "
              f"{100 * both / max(depth, 1):.1f} % pass the mesh checks (recall "
              f"{100 * both / max(mesh, 1):.1f} %), {100 * hit / max(depth, 1):.1f} % are "
              f"labelled successes (base {100 * label / max(n_seen, 1):.1f} %); "
              f"{seconds[cup] / max(len(frames), 1):.2f} s per frame")


if __name__ == "__main__":
    main()
