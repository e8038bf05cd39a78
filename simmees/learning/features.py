"""Per-point input features of the learned baselines, with local shape (numpy + scipy).

Version 2 of the input (``FEATURES_VERSION``; version 1 is :func:`simmees.learning.models.
point_features`, the 11 channels without local shape). Per point of one sample, camera frame
(OpenCV optical, metres) unless stated, D = ``D_LOCAL`` = 38 channels:

- the 11 version-1 channels: position relative to the cloud mean (3), the cloud's unit normal
  (3), colour (3, [0, 1]), height above the ground (world z through ``cam_pose``, × 5) and the
  normal's world z (1);
- per radius r in ``RADII`` (1.5 and 2.5 cm: the two cups' lip radii), over the point's at most
  ``K_NEAR`` nearest neighbours within r: the PCA normal (3, the eigenvector of the smallest
  eigenvalue, oriented towards the camera), the curvature λ0 / Σλ (× 10), the linearity
  (λ2 − λ1) / λ2, the neighbour fraction (count / ``K_NEAR``), |n · n_pca| (the cloud normal's
  agreement), the point's offset from the neighbourhood mean along n_pca (/ r: > 0 a bump, < 0 a
  dent), the PCA normal's world z, its facing −n_pca · p / |p| and the largest camera-depth step
  to a neighbour (× 10, ≤ 1) — 11 per radius, so a suction seal's flat cup-sized patch is visible
  to the network;
- over a 5 cm neighbourhood (``WIDE``, on at most ``WIDE_POINTS`` points of the cloud, ``K_WIDE``
  neighbours): the two tangent spreads √λ1, √λ2 and the normal spread √λ0 (× 20, × 20, × 50),
  the height below the highest neighbour (m × 10) and the neighbour fraction — what fits between
  the jaws and what stands above the point.

The same function serves training (as the :class:`LocalShape` dataset transform, after the
augmentation, so the PCA normals follow a rotated sample) and prediction, on clouds of the same
number of points: neighbourhood counts depend on the density, so ``simmees predict`` samples
the checkpoint's ``points`` by default.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["FEATURES_VERSION", "D_LOCAL", "RADII", "PCA_NORMAL_COLUMNS", "local_shape_features",
           "pca_normals", "LocalShape"]

FEATURES_VERSION = 2
RADII = (0.015, 0.025)  # m
K_NEAR = 32
WIDE = 0.05  # m
WIDE_POINTS = 512
K_WIDE = 48
D_LOCAL = 11 + 11 * len(RADII) + 5
#: the columns of the PCA normal at each of ``RADII`` in the features
PCA_NORMAL_COLUMNS = tuple(slice(11 + 11 * j, 14 + 11 * j) for j in range(len(RADII)))


_IU = (np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2]))


def _moments(src: np.ndarray, nb: np.ndarray, centre: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Offsets d = src[nb] − centre (M, k, 3) of each point's neighbours and their products
    d_i d_j (M, k, 6) for the upper triangle ``_IU``: gathered once, summed per radius."""
    d = src[nb] - centre[:, None, :]
    return d, d[..., _IU[0]] * d[..., _IU[1]]


def _pca(d: np.ndarray, outer: np.ndarray, mask: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Masked neighbourhood PCA from :func:`_moments`: (eigenvalues (M, 3) ascending,
    eigenvectors (M, 3, 3) as columns, the neighbourhood mean's offset (M, 3), counts (M,))."""
    w = mask.astype(np.float64)[:, None, :]  # (M, 1, k)
    cnt = w.sum(axis=2)[:, 0]
    inv = 1.0 / np.maximum(cnt, 1.0)
    m1 = (w @ d)[:, 0] * inv[:, None]
    m2 = (w @ outer)[:, 0] * inv[:, None]
    cov = np.empty((len(d), 3, 3))
    cov[:, _IU[0], _IU[1]] = m2
    cov[:, _IU[1], _IU[0]] = m2
    cov -= m1[:, :, None] * m1[:, None, :]
    lam, vec = np.linalg.eigh(cov)
    return np.maximum(lam, 0.0), vec, m1, cnt


def _oriented(n: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``n`` (M, 3) flipped to face the camera at the origin (n · p < 0)."""
    return np.where((np.einsum("mi,mi->m", n, p) > 0)[:, None], -n, n)


def pca_normals(points: np.ndarray, radius: float, k: int = K_NEAR) -> np.ndarray:
    """Unit PCA normals (N, 3) of camera-frame ``points`` (N, 3) over each point's at most ``k``
    nearest neighbours within ``radius`` m, facing the camera (the suction predictions' direction;
    a point without 3 neighbours keeps the camera-facing −p / |p|)."""
    p = np.asarray(points, np.float64)
    if len(p) == 0:
        return np.zeros((0, 3))
    k = min(k, len(p))
    dist, nb = cKDTree(p).query(p, k=k, distance_upper_bound=radius)
    nb = np.atleast_2d(nb.reshape(len(p), k))
    mask = np.isfinite(dist.reshape(len(p), k))
    nb = np.where(mask, nb, np.arange(len(p))[:, None])
    _, vec, _, cnt = _pca(*_moments(p, nb, p), mask)
    n = _oriented(vec[:, :, 0], p)
    view = -p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-12)
    return np.where((cnt >= 3)[:, None], n, view)


def local_shape_features(points: np.ndarray, normals: np.ndarray, colors: np.ndarray,
                         cam_pose: np.ndarray, rng: np.random.Generator | None = None
                         ) -> np.ndarray:
    """(N, D_LOCAL) float32 features (module docstring) of one cloud: camera-frame ``points``
    and unit ``normals`` (N, 3), ``colors`` (N, 3) in [0, 1], ``cam_pose`` (4, 4)
    T_world_camera; ``rng`` picks the wide neighbourhood's subsample (default seed 0)."""
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    cam = np.asarray(cam_pose, np.float64)
    N = len(p)
    if N == 0:
        return np.zeros((0, D_LOCAL), np.float32)
    rz = cam[2, :3]
    height = p @ rz + cam[2, 3]
    base = [p - p.mean(axis=0), n, np.asarray(colors, np.float64), 5 * height[:, None],
            (n @ rz)[:, None]]
    view = p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-12)
    tree = cKDTree(p)
    k = min(K_NEAR, N)
    dist, nb = tree.query(p, k=k, distance_upper_bound=max(RADII))
    dist, nb = dist.reshape(N, k), nb.reshape(N, k)
    nb = np.where(np.isfinite(dist), nb, np.arange(N)[:, None])
    feats = base
    d, outer = _moments(p, nb, p)
    for r in RADII:
        mask = dist <= r
        lam, vec, m1, cnt = _pca(d, outer, mask)
        npca = _oriented(vec[:, :, 0], p)
        tot = np.maximum(lam.sum(axis=1), 1e-12)
        curv = lam[:, 0] / tot
        lin = (lam[:, 2] - lam[:, 1]) / np.maximum(lam[:, 2], 1e-12)
        offset = -np.einsum("mi,mi->m", m1, npca) / r
        step = np.where(mask, np.abs(d[..., 2]), 0.0).max(axis=1)
        feats += [npca, 10 * curv[:, None], lin[:, None], (cnt / K_NEAR)[:, None],
                  np.abs(np.einsum("mi,mi->m", n, npca))[:, None], offset[:, None],
                  (npca @ rz)[:, None], (-np.einsum("mi,mi->m", npca, view))[:, None],
                  np.minimum(10 * step, 1.0)[:, None]]
    rng = rng or np.random.default_rng(0)
    sub = np.sort(rng.choice(N, WIDE_POINTS, replace=False)) if N > WIDE_POINTS else np.arange(N)
    kw = min(K_WIDE, len(sub))
    dw, nw = cKDTree(p[sub]).query(p, k=kw, distance_upper_bound=WIDE)
    dw, nw = dw.reshape(N, kw), nw.reshape(N, kw)
    mw = np.isfinite(dw)
    nw = np.where(mw, nw, 0)
    lam, _, _, cnt = _pca(*_moments(p[sub], nw, p), mw)
    hs = np.where(mw, height[sub][nw], -np.inf).max(axis=1)
    below = np.where(np.isfinite(hs), np.maximum(hs - height, 0.0), 0.0)
    s = np.sqrt(lam)
    feats += [20 * s[:, 2:3], 20 * s[:, 1:2], 50 * s[:, 0:1], 10 * below[:, None],
              (cnt / kw)[:, None]]
    return np.concatenate(feats, axis=1).astype(np.float32)


class LocalShape:
    """Dataset transform ``(sample, rng) -> sample`` adding ``point_features`` (N, D_LOCAL)
    float32 from the sample's points / normals / colors / cam_pose (:func:`local_shape_features`).
    Put it after any geometric augmentation."""

    def __call__(self, sample: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
        sample["point_features"] = local_shape_features(
            sample["points"], sample["normals"], sample["colors"], sample["cam_pose"], rng)
        return sample

    def __repr__(self) -> str:
        return "LocalShape()"
