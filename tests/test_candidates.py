"""Candidate sampling: FPS coverage, Darboux frames, grasp and suction poses."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from simmees.assets.end_effectors import get_end_effector
from simmees.config import CandidateConfig
from simmees.generation.analytic.candidates import (
    darboux_frames,
    farthest_point_sampling,
    grasp_candidates,
    sample_candidates,
    sample_surface_points,
    suction_candidates,
)


def cloud(mesh, n=3000, seed=0, instance=1):
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return pts, mesh.face_normals[face], np.full(n, instance)


def sphere_cloud(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return 0.05 * v + [0, 0, 0.05], v


def test_fps_covers_better_than_random():
    g = np.stack(np.meshgrid(np.linspace(0, 1, 50), np.linspace(0, 1, 50)), -1).reshape(-1, 2)
    pts = np.column_stack([g, np.zeros(len(g))])
    idx = farthest_point_sampling(pts, 25, np.random.default_rng(0))
    assert len(np.unique(idx)) == 25
    cover = cKDTree(pts[idx]).query(pts)[0].max()
    assert cover <= 2 * np.hypot(0.1, 0.1) + 1e-9  # FPS is a 2-approximation of k-centre
    rnd = [cKDTree(pts[np.random.default_rng(s).choice(len(pts), 25, replace=False)])
           .query(pts)[0].max() for s in range(10)]
    assert cover < np.mean(rnd)
    assert len(farthest_point_sampling(pts[:7], 25, np.random.default_rng(0))) == 7


def check_frames(frames, normals):
    eye = np.einsum("nji,njk->nik", frames, frames)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(frames), 1.0, atol=1e-9)
    assert np.all(np.sum(frames[:, :, 0] * normals, axis=1) > 0)  # v1 outward


def test_darboux_on_sphere_and_cylinder():
    p, n = sphere_cloud()
    q = np.arange(0, 3000, 30)
    f = darboux_frames(p, n, q, 0.015)
    check_frames(f, n[q])
    assert np.all(np.sum(f[:, :, 0] * n[q], axis=1) > 0.98)
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.3, sections=128)
    p, n, _ = cloud(cyl, 6000)
    side = np.flatnonzero((np.abs(n[:, 2]) < 0.1) & (np.abs(p[:, 2]) < 0.1))[:50]
    f = darboux_frames(p, n, side, 0.015)
    check_frames(f, n[side])
    assert np.all(np.abs(f[:, 2, 2]) > 0.95)  # v3: the axis, along which normals do not turn


def test_grasp_candidates_follow_the_frame_convention():
    box = trimesh.creation.box((0.06, 0.05, 0.04))
    p, n, ids = cloud(box)
    ids[:200] = 0  # ground/background points are ignored
    rng = np.random.default_rng(3)
    surf = sample_surface_points(p, n, ids, 20, 0.015, rng)
    assert len(surf) == 20 and np.all(surf.instance_ids == 1)
    ee = get_end_effector("fetch")
    c = grasp_candidates(surf, ee, rotations=6, standoffs=3, rng=rng)
    assert len(c) == 20 * 6 * 3 and c.poses.shape == (360, 4, 4)
    R = c.poses[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    np.testing.assert_allclose(c.poses[:, :3, 3], c.points)
    np.testing.assert_allclose(R[:, :, 0], -surf.frames[c.point_index, :, 0], atol=1e-12)
    assert np.all(np.sum(R[:, :, 0] * c.normals, axis=1) < -0.99)  # approach into the box
    assert np.all((c.depths >= 0) & (c.depths <= ee.spec.finger_depth))
    assert np.all((c.angles >= 0) & (c.angles < 2 * np.pi))
    np.testing.assert_allclose(c.widths, ee.spec.max_width)
    # the jaws look the same after a half turn: a point's 6 rotations are evenly spread modulo
    # pi (pi / 6 apart), each angle still anywhere in [0, 2 pi)
    per_point = c.angles.reshape(20, 6, 3)[:, :, 0]
    np.testing.assert_allclose(np.diff(np.sort(per_point % np.pi, axis=1), axis=1), np.pi / 6,
                               atol=1e-9)
    assert np.any(per_point > np.pi)
    sub = c.subset(c.depths < 0.03)
    assert 0 < len(sub) < len(c) and sub.poses.shape[0] == len(sub)


def test_suction_candidates_and_seeding():
    p, n = sphere_cloud()
    ids = np.full(len(p), 4)
    cfg = CandidateConfig(suction_points_per_object=30)
    a = sample_candidates(p, n, ids, get_end_effector("suction_15mm"), cfg,
                          np.random.default_rng(1))
    b = sample_candidates(p, n, ids, get_end_effector("suction_15mm"), cfg,
                          np.random.default_rng(1))
    c = sample_candidates(p, n, ids, get_end_effector("suction_15mm"), cfg,
                          np.random.default_rng(2))
    np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.array_equal(a.points, c.points)
    np.testing.assert_allclose(a.poses[:, :3, 0], -a.normals, atol=1e-12)
    np.testing.assert_allclose(a.poses[:, :3, 3], a.points)
    np.testing.assert_allclose(np.linalg.det(a.poses[:, :3, :3]), 1.0, atol=1e-9)
    assert np.all(a.instance_ids == 4) and len(a) == 30
    with pytest.raises(ValueError, match="parallel jaw"):
        suction_candidates(sample_surface_points(p, n, ids, 3, 0.015, np.random.default_rng(0)),
                           get_end_effector("fetch"))


def test_counts_per_object():
    a, na = sphere_cloud(2000, 0)
    b, nb = sphere_cloud(2000, 1)
    pts, nrm = np.concatenate([a, b + [0.3, 0, 0]]), np.concatenate([na, nb])
    ids = np.repeat([1, 2], 2000)
    cfg = CandidateConfig(grasp_points_per_object=15, grasp_rotations=4, grasp_standoffs=2)
    c = sample_candidates(pts, nrm, ids, get_end_effector("robotiq_2f140"), cfg,
                          np.random.default_rng(0))
    assert np.bincount(c.instance_ids).tolist() == [0, 120, 120]


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_frames_rotate_with_the_cloud(seed):
    box = trimesh.creation.box((0.05, 0.04, 0.03))
    p, n, ids = cloud(box, 1500, seed=seed % 1000)
    R = Rotation.random(random_state=seed).as_matrix()
    surf = sample_surface_points(p @ R.T, n @ R.T, ids, 10, 0.01, np.random.default_rng(seed))
    check_frames(surf.frames, surf.normals)
    # on a box face every neighbour normal is the face normal: v1 is exactly the normal
    flat = np.einsum("ni,ni->n", surf.frames[:, :, 0], surf.normals) > 0.999
    assert flat.mean() > 0.5


def test_no_two_rotations_of_a_point_are_the_same_jaw_grasp():
    """Regression: the rotations were spread over the full turn, so with an even count rotation
    k and k + count / 2 of a point were one grasp twice (the jaws look the same after a half
    turn; every stored collision verdict of such pairs agreed). ``symmetry=1`` is that sampler,
    draw for draw."""
    p, n = sphere_cloud()
    ids = np.full(len(p), 1)
    surf = sample_surface_points(p, n, ids, 25, 0.015, np.random.default_rng(0))
    ee = get_end_effector("fetch")
    c = grasp_candidates(surf, ee, rotations=12, standoffs=2, rng=np.random.default_rng(5))
    per_point = (c.angles.reshape(25, 12, 2)[:, :, 0] % np.pi)
    gaps = np.diff(np.sort(per_point, axis=1), axis=1)
    assert gaps.min() > np.pi / 12 - 1e-9  # distinct modulo the half turn
    old = grasp_candidates(surf, ee, rotations=12, standoffs=2, rng=np.random.default_rng(5),
                           symmetry=1)
    old_pp = old.angles.reshape(25, 12, 2)[:, :, 0]
    np.testing.assert_allclose((old_pp[:, 6:] - old_pp[:, :6]), np.pi, atol=1e-9)  # duplicates
    # the old sampler's draws: the offset and the standoffs are the first draws of the stream
    rng = np.random.default_rng(5)
    offset = rng.random((25, 1))
    np.testing.assert_allclose(old_pp, (np.arange(12)[None, :] + offset) * (2 * np.pi / 12))
    np.testing.assert_allclose(c.depths, old.depths)
    with pytest.raises(ValueError, match="symmetry must be >= 1"):
        grasp_candidates(surf, ee, rotations=4, standoffs=1, rng=rng, symmetry=0)


def test_standoff_range_scales_the_standoffs_and_keeps_the_draws():
    """``standoff_range`` (fractions of the finger depth): (0, 1) is [0, d] as before; the
    authors' 1-7 cm for the Fetch's 6 cm fingers is (1/6, 7/6); same draws either way."""
    p, n = sphere_cloud()
    surf = sample_surface_points(p, n, np.full(len(p), 1), 20, 0.015, np.random.default_rng(0))
    ee = get_end_effector("fetch")
    d = ee.spec.finger_depth
    base = grasp_candidates(surf, ee, rotations=4, standoffs=3, rng=np.random.default_rng(2))
    same = grasp_candidates(surf, ee, rotations=4, standoffs=3, rng=np.random.default_rng(2),
                            standoff_range=(0.0, 1.0))
    np.testing.assert_array_equal(base.depths, same.depths)
    lo, hi = 0.01 / d, 0.07 / d
    far = grasp_candidates(surf, ee, rotations=4, standoffs=3, rng=np.random.default_rng(2),
                           standoff_range=(lo, hi))
    assert far.depths.min() >= 0.01 and far.depths.max() <= 0.07
    assert far.depths.max() > d  # past the finger depth: the palm reaches beyond the point
    np.testing.assert_allclose(far.depths, 0.01 + base.depths * (hi - lo))
    np.testing.assert_array_equal(far.angles, base.angles)
    with pytest.raises(ValueError, match="standoff_range"):
        grasp_candidates(surf, ee, rotations=4, standoffs=1, rng=np.random.default_rng(2),
                         standoff_range=(0.5, 0.2))
