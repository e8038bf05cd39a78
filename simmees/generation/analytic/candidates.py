"""Grasp and suction candidates: farthest-point samples, Darboux frames, approach poses.

Inputs are a world-frame object cloud: ``points`` (N, 3) float, outward unit ``normals`` (N, 3)
and ``instance_ids`` (N,) int (points with id ≤ 0 — ground/background — are ignored). Poses follow
docs/conventions.md: a parallel-jaw pose is T_world_grasp with x = approach = −v1 (into the object),
origin = the sampled surface point, and the candidate's ``depth`` = its standoff s ∈ [0, d]
(the fingertips reach s past the surface); a suction pose has x = −n, origin = the point.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, fields

import numpy as np
from scipy.spatial import cKDTree

from simmees.assets.end_effectors import EndEffector
from simmees.config import CandidateConfig

log = logging.getLogger(__name__)

__all__ = [
    "SurfacePoints",
    "GraspCandidates",
    "SuctionCandidates",
    "farthest_point_sampling",
    "darboux_frames",
    "tangent_basis",
    "suction_poses",
    "sample_surface_points",
    "grasp_candidates",
    "suction_candidates",
    "sample_candidates",
]


class _Arrays:
    """Mixin: length and boolean/index subsetting over all array fields."""

    def __len__(self) -> int:
        return len(self.instance_ids)  # type: ignore[attr-defined]

    def subset(self, index: np.ndarray):
        """A copy holding only the rows ``index`` (bool mask or integer indices)."""
        kw = {}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            kw[f.name] = v[index] if isinstance(v, np.ndarray) else v
        return type(self)(**kw)


@dataclass
class SurfacePoints(_Arrays):
    """Farthest-point samples with their Darboux frames (M points).

    Attributes:
        points: (M, 3) float64 world-frame surface points.
        normals: (M, 3) float64 outward unit normals from the input cloud.
        instance_ids: (M,) int32 instance of each point (1..K).
        frames: (M, 3, 3) float64 Darboux frames, columns [v1 | v2 | v3]: v1 = outward surface
            normal (eigenvector of the largest eigenvalue of Σ n nᵀ, flipped to agree with the
            point normal), v2 / v3 = curvature axes (middle / smallest eigenvalue), right-handed.
        cloud_index: (M,) int64 row of each point in the input cloud.
    """

    points: np.ndarray
    normals: np.ndarray
    instance_ids: np.ndarray
    frames: np.ndarray
    cloud_index: np.ndarray


@dataclass
class GraspCandidates(_Arrays):
    """Parallel-jaw candidates (M = points × rotations × standoffs).

    Attributes:
        end_effector: gripper name.
        instance_ids: (M,) int32 target instance.
        points: (M, 3) float64 surface point (the pose origin), world frame.
        normals: (M, 3) float64 outward normal at the point.
        poses: (M, 4, 4) float64 T_world_grasp (x = approach, y = closing, z = x × y).
        widths: (M,) float64 jaw opening (the gripper's max opening).
        depths: (M,) float64 standoff s: fingertips reach s past the origin along x.
        angles: (M,) float64 rotation about the approach axis, radians in [0, 2π).
        point_index: (M,) int64 row in the :class:`SurfacePoints` the candidate came from.
    """

    end_effector: str
    instance_ids: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    poses: np.ndarray
    widths: np.ndarray
    depths: np.ndarray
    angles: np.ndarray
    point_index: np.ndarray


@dataclass
class SuctionCandidates(_Arrays):
    """Suction candidates, one per surface point (M).

    Attributes:
        end_effector: suction cup name.
        instance_ids: (M,) int32 target instance.
        points: (M, 3) float64 contact point, world frame (pose origin).
        normals: (M, 3) float64 outward unit normal (approach = −normal).
        poses: (M, 4, 4) float64 T_world_grasp with x = −normal (see :func:`suction_poses`).
        point_index: (M,) int64 row in the :class:`SurfacePoints` the candidate came from.
    """

    end_effector: str
    instance_ids: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    poses: np.ndarray
    point_index: np.ndarray


def farthest_point_sampling(
    points: np.ndarray, count: int, rng: np.random.Generator
) -> np.ndarray:
    """(min(count, N),) int64 indices of iterative farthest-point samples of ``points`` (N, 3).

    The first sample is drawn uniformly with ``rng``; each next one maximises the distance to
    those already chosen.
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    count = min(int(count), n)
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    out = np.empty(count, dtype=np.int64)
    out[0] = rng.integers(n)
    dist = np.sum((p - p[out[0]]) ** 2, axis=1)
    for i in range(1, count):
        out[i] = int(np.argmax(dist))
        np.minimum(dist, np.sum((p - p[out[i]]) ** 2, axis=1), out=dist)
    return out


def darboux_frames(
    points: np.ndarray,
    normals: np.ndarray,
    query_index: np.ndarray,
    radius: float,
    tree: cKDTree | None = None,
    min_alignment: float = 0.5,
) -> np.ndarray:
    """(M, 3, 3) Darboux frames [v1 | v2 | v3] at ``points[query_index]`` (see SurfacePoints).

    N(t) = Σ n nᵀ over the cloud normals within ``radius`` (m) of the query point. Where the
    neighbourhood straddles a sharp edge the top eigenvector can be another face's normal;
    when |v1 · n| < ``min_alignment`` the point's own normal is used as v1 instead (and v2 is the
    middle eigenvector made orthogonal to it), so v1 always points out of the point's surface.
    """
    p = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    q = np.asarray(query_index, dtype=np.int64)
    tree = cKDTree(p) if tree is None else tree
    nbrs = tree.query_ball_point(p[q], r=radius)
    lens = np.fromiter((len(b) for b in nbrs), dtype=np.int64, count=len(q))
    flat = np.concatenate([np.asarray(b, dtype=np.int64) for b in nbrs]) if len(q) else q
    owner = np.repeat(np.arange(len(q)), lens)
    outer = nrm[flat, :, None] * nrm[flat, None, :]
    cov = np.zeros((len(q), 3, 3))
    np.add.at(cov, owner, outer)
    _, vec = np.linalg.eigh(cov)  # ascending eigenvalues
    v1, v2 = vec[:, :, 2], vec[:, :, 1]
    flip = np.sum(v1 * nrm[q], axis=1) < 0  # rotate 180° about v3: v1, v2 -> -v1, -v2
    v1[flip] *= -1.0
    v2[flip] *= -1.0
    bad = np.sum(v1 * nrm[q], axis=1) < min_alignment
    if bad.any():
        v1[bad] = nrm[q][bad]
        w = v2[bad] - np.sum(v2[bad] * v1[bad], axis=1, keepdims=True) * v1[bad]
        small = np.linalg.norm(w, axis=1) < 1e-6
        w[small] = np.cross(v1[bad][small], vec[bad][small][:, :, 0])
        v2[bad] = w / np.linalg.norm(w, axis=1, keepdims=True)
    v3 = np.cross(v1, v2)
    return np.stack([v1, v2, v3], axis=2)


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic unit tangents (t1, t2), each (N, 3), with (−n, t1, t2) right-handed.

    t1 = normalize(a × (−n)) with a the world axis least aligned with n; t2 = (−n) × t1. This
    is the in-plane orientation of suction poses and of the seal models' vertex rings.
    """
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    x = -n
    axis = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = np.cross(axis, x)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(x, t1)
    return t1, t2


def suction_poses(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N, 4, 4) T_world_grasp for suction: x = −n, y = t1, z = t2 (:func:`tangent_basis`)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_basis(n)
    T = np.tile(np.eye(4), (len(p), 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = -n, t1, t2, p
    return T


def sample_surface_points(
    points: np.ndarray,
    normals: np.ndarray,
    instance_ids: np.ndarray,
    per_object: int,
    radius: float,
    rng: np.random.Generator,
) -> SurfacePoints:
    """FPS ``per_object`` points of every instance (id ≥ 1) and their Darboux frames."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    ids = np.asarray(instance_ids).reshape(-1)
    if not len(p) == len(n) == len(ids):
        raise ValueError(f"points {p.shape}, normals {n.shape}, ids {ids.shape} differ in N")
    chunks = []
    for inst in np.unique(ids[ids > 0]):
        rows = np.flatnonzero(ids == inst)
        pick = farthest_point_sampling(p[rows], per_object, rng)
        frames = darboux_frames(p[rows], n[rows], pick, radius)
        chunks.append((rows[pick], frames))
    if not chunks:
        e = np.zeros((0, 3))
        return SurfacePoints(e, e.copy(), np.zeros(0, np.int32), np.zeros((0, 3, 3)),
                             np.zeros(0, np.int64))
    idx = np.concatenate([c[0] for c in chunks])
    return SurfacePoints(
        points=p[idx], normals=n[idx], instance_ids=ids[idx].astype(np.int32),
        frames=np.concatenate([c[1] for c in chunks]), cloud_index=idx.astype(np.int64),
    )


def grasp_candidates(
    surface: SurfacePoints,
    end_effector: EndEffector,
    rotations: int,
    standoffs: int,
    rng: np.random.Generator,
    symmetry: int = 2,
    standoff_range: tuple[float, float] = (0.0, 1.0),
) -> GraspCandidates:
    """Parallel-jaw candidates: ``rotations`` × ``standoffs`` per surface point.

    Rotations about the approach are evenly spaced over one symmetry period [0, 2π /
    ``symmetry``) with one random offset per point, and each gets a random whole number of
    periods on top; standoffs stratified-uniform in ``standoff_range`` × finger_depth
    ((0, 1): [0, finger_depth], the paper's; the same draws for any range). So each angle and
    standoff is marginally uniform (angles in [0, 2π)) while a point's grasps cover the
    distinct ones evenly: with ``symmetry`` 2 (jaws that look the same after a half turn, as
    every built-in one does) no two rotations of a point are the same grasp. ``symmetry`` 1
    spreads them over the full turn (the sampler before
    ``CandidateConfig.grasp_rotation_symmetry``; the same draws). Width = the gripper's max
    opening.
    """
    if end_effector.is_suction:
        raise ValueError(f"{end_effector.name} is a suction cup; use suction_candidates")
    m, nr, ns, symmetry = len(surface), int(rotations), int(standoffs), int(symmetry)
    if symmetry < 1:
        raise ValueError(f"symmetry must be >= 1, got {symmetry}")
    lo, hi = (float(v) for v in standoff_range)
    if not 0.0 <= lo <= hi:
        raise ValueError(f"standoff_range must be 0 <= low <= high, got {standoff_range}")
    period = 2 * np.pi / symmetry
    d = end_effector.spec.finger_depth
    ang = (np.arange(nr)[None, :] + rng.random((m, 1))) * (period / nr)  # (m, nr)
    std = lo * d + (np.arange(ns)[None, :] + rng.random((m, ns))) * ((hi - lo) * d / ns)
    if symmetry > 1:  # drawn after the standoffs: symmetry 1 keeps the earlier draws
        ang = ang + period * rng.integers(0, symmetry, size=(m, nr))
    x = -surface.frames[:, :, 0]
    v2 = surface.frames[:, :, 1]
    w = np.cross(x, v2)
    c, s = np.cos(ang)[..., None], np.sin(ang)[..., None]
    y = c * v2[:, None, :] + s * w[:, None, :]  # (m, nr, 3)
    z = np.cross(x[:, None, :], y)
    R = np.stack([np.broadcast_to(x[:, None, :], y.shape), y, z], axis=3)  # (m, nr, 3, 3)
    total = m * nr * ns
    poses = np.tile(np.eye(4), (total, 1, 1))
    poses[:, :3, :3] = np.repeat(R.reshape(m * nr, 3, 3), ns, axis=0)
    pidx = np.repeat(np.arange(m), nr * ns)
    poses[:, :3, 3] = surface.points[pidx]
    return GraspCandidates(
        end_effector=end_effector.name,
        instance_ids=surface.instance_ids[pidx],
        points=surface.points[pidx],
        normals=surface.normals[pidx],
        poses=poses,
        widths=np.full(total, end_effector.spec.max_width),
        depths=np.repeat(std[:, None, :], nr, axis=1).reshape(-1),
        angles=np.repeat(ang.reshape(-1), ns),
        point_index=pidx.astype(np.int64),
    )


def suction_candidates(surface: SurfacePoints, end_effector: EndEffector) -> SuctionCandidates:
    """One normal-aligned suction candidate per surface point."""
    if not end_effector.is_suction:
        raise ValueError(f"{end_effector.name} is a parallel jaw; use grasp_candidates")
    return SuctionCandidates(
        end_effector=end_effector.name,
        instance_ids=surface.instance_ids.copy(),
        points=surface.points.copy(),
        normals=surface.normals.copy(),
        poses=suction_poses(surface.points, surface.normals),
        point_index=np.arange(len(surface), dtype=np.int64),
    )


def sample_candidates(
    points: np.ndarray,
    normals: np.ndarray,
    instance_ids: np.ndarray,
    end_effector: EndEffector,
    config: CandidateConfig,
    rng: np.random.Generator,
) -> GraspCandidates | SuctionCandidates:
    """Cloud → candidates for one end effector, with the counts of ``config``."""
    if end_effector.is_suction:
        surf = sample_surface_points(points, normals, instance_ids,
                                     config.suction_points_per_object, config.darboux_radius, rng)
        return suction_candidates(surf, end_effector)
    surf = sample_surface_points(points, normals, instance_ids, config.grasp_points_per_object,
                                 config.darboux_radius, rng)
    return grasp_candidates(surf, end_effector, config.grasp_rotations, config.grasp_standoffs,
                            rng, config.grasp_rotation_symmetry, config.grasp_standoff_range)
