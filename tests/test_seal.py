"""Seal models on the paper's corner cases (Fig. 6): spider web rejects, Dex-Net is fooled."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from simmees.assets.end_effectors import get_end_effector
from simmees.config import SealConfig
from simmees.generation.candidates import tangent_basis
from simmees.generation.geometry import SceneGeometry
from simmees.generation.seal import DexNetSeal, SealFailure, SpiderWebSeal

CUP = get_end_effector("suction_15mm")
TOP = 0.03  # slab top face height
UP = np.array([[0.0, 0.0, 1.0]])
CENTRE = np.array([[0.0, 0.0, TOP]])


def slab(size=0.1, height=TOP, centre=(0.0, 0.0)):
    m = trimesh.creation.box((size, size, height))
    m.apply_translation([centre[0], centre[1], height / 2])
    return m


def minus(a, b):
    return trimesh.boolean.difference([a, b], engine="manifold")


def both(meshes, point=CENTRE, normal=UP, target=1):
    g = SceneGeometry.from_meshes(meshes)
    web = SpiderWebSeal.from_config(CUP, SealConfig()).diagnose(g, point, normal, [target])
    dex = DexNetSeal.from_config(CUP, SealConfig()).diagnose(g, point, normal, [target])
    return web, dex


def test_tangent_frame_used_by_the_tests():
    t1, t2 = tangent_basis(UP)  # vertex 0 of each ring lies along t1
    np.testing.assert_allclose(t1, [[0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(t2, [[1, 0, 0]], atol=1e-12)


def test_spider_web_pattern():
    web = SpiderWebSeal(CUP)
    v = web.vertices(CENTRE, UP)
    assert v.shape == (1, 960, 3) and web.num_vertices == 960
    r = np.linalg.norm(v[0] - CENTRE[0], axis=1).reshape(15, 64)
    np.testing.assert_allclose(r[:, 0], 0.015 * np.arange(1, 16) / 15)
    assert r.max() == pytest.approx(0.015)  # the outer ring is the lip (the authors' code lost it)


@pytest.mark.parametrize("meshes,point", [
    ([slab()], CENTRE),
    ([trimesh.creation.icosphere(5, 0.1).apply_translation([0, 0, 0.1])], [[0, 0, 0.2]]),
])
def test_flat_face_and_large_sphere_accepted_by_both(meshes, point):
    web, dex = both(meshes, np.array(point, dtype=float))
    assert web.ok[0] and dex.ok[0]
    assert web.max_strain[0] < 0.05


def hole():
    drill = trimesh.creation.cylinder(radius=0.004, height=0.1)
    return minus(slab(), drill.apply_translation([0.0, 0.007, 0.0]))


def groove():  # 3 mm wide, 5 mm deep, 4.5-7.5 mm off the centre, between Dex-Net's vertices
    cut = trimesh.creation.box(bounds=[[-0.1, 0.0045, TOP - 0.005], [0.1, 0.0075, TOP + 0.01]])
    return minus(slab(), cut)


def protrusion():
    bump = trimesh.creation.cylinder(radius=0.003, height=0.004)
    bump.apply_translation([0.0, 0.007, TOP + 0.002 - 1e-4])
    return trimesh.boolean.union([slab(), bump], engine="manifold")


def rough():
    rng = np.random.default_rng(7)
    n, step = 81, 0.001
    xs = (np.arange(n) - n // 2) * step
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    gz = TOP + rng.uniform(-0.0005, 0.0005, gx.shape)
    gz[n // 2, n // 2] = TOP
    verts = np.stack([gx, gy, gz], -1).reshape(-1, 3)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    i = i.ravel()
    faces = np.concatenate([np.stack([i, i + n, i + 1], 1), np.stack([i + 1, i + n, i + n + 1], 1)])
    return trimesh.Trimesh(verts, faces, process=False)


def concave():  # a spherical dimple 12 mm across, 4 mm deep, candidate at its bottom
    ball = trimesh.creation.icosphere(5, 0.02).apply_translation([0, 0, TOP + 0.02 - 0.004])
    return minus(slab(), ball)


CORNER_CASES = {
    "hole": ([hole()], CENTRE),
    "groove": ([groove()], CENTRE),
    "protrusion": ([protrusion()], CENTRE),
    "rough": ([rough()], CENTRE),
    "concave": ([concave()], np.array([[0.0, 0.0, TOP - 0.004]])),
}


@pytest.mark.parametrize("case", sorted(CORNER_CASES))
def test_corner_cases_spider_rejects_dexnet_accepts(case):
    meshes, point = CORNER_CASES[case]
    web, dex = both(meshes, point)
    assert not web.ok[0], f"spider web accepted {case}"
    assert dex.ok[0], f"Dex-Net rejected {case} (strain {dex.max_strain[0]:.3f})"


def side_by_side(gap):
    """Target's edge 14.2 mm from the candidate along the bisector of two Dex-Net vertices."""
    u = math.radians(22.5)
    rot = trimesh.transformations.rotation_matrix(-u, [0, 0, 1])
    # in the rotated frame, +y is the direction u = cos(22.5) t1 + sin(22.5) t2 (t1 = y, t2 = x)
    target = trimesh.creation.box(bounds=[[-0.05, -0.08, 0.0], [0.05, 0.0142, TOP]])
    other = trimesh.creation.box(bounds=[[-0.05, 0.0142 + gap, 0.0], [0.05, 0.09, TOP]])
    return [target.apply_transform(rot), other.apply_transform(rot)]


def overlapped():
    plate = trimesh.creation.box(bounds=[[-0.05, 0.008, TOP], [0.05, 0.06, TOP + 0.003]])
    return [slab(), plate]


@pytest.mark.parametrize("meshes,reasons", [
    (side_by_side(0.0005), {SealFailure.GROUND, SealFailure.OTHER_OBJECT}),
    (side_by_side(0.003), {SealFailure.GROUND}),
    (overlapped(), {SealFailure.OTHER_OBJECT}),
])
def test_neighbouring_objects_fool_only_dexnet(meshes, reasons):
    web, dex = both(meshes)
    assert not web.ok[0] and SealFailure(web.reason[0]) in reasons
    assert dex.ok[0]


def test_off_the_edge_misses_without_ground():
    g = SceneGeometry.from_meshes([slab()], ground=False)
    web = SpiderWebSeal(CUP).diagnose(g, [[0.045, 0.0, TOP]], UP, [1])
    assert web.reason[0] == SealFailure.MISS
    dex = DexNetSeal(CUP).diagnose(g, [[0.045, 0.0, TOP]], UP, [1])
    assert dex.reason[0] == SealFailure.MISS


def test_wrong_target_and_approach_flag():
    g = SceneGeometry.from_meshes([slab(), slab(centre=(0.3, 0.0))])
    web = SpiderWebSeal(CUP).diagnose(g, CENTRE, UP, [2], approach_ok=[True])
    assert web.reason[0] == SealFailure.OTHER_OBJECT
    web = SpiderWebSeal(CUP).diagnose(g, CENTRE, UP, [1], approach_ok=[False])
    assert web.reason[0] == SealFailure.APPROACH_COLLISION and not web.ok[0]


def test_evaluate_matches_diagnose_on_a_mixed_batch():
    meshes = [groove(), slab(centre=(0.3, 0.0))]
    g = SceneGeometry.from_meshes(meshes)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.06, 0.36, 300), rng.uniform(-0.06, 0.06, 300),
                           np.full(300, TOP)])
    tid = np.where(pts[:, 0] > 0.15, 2, 1)
    for model in (SpiderWebSeal(CUP), DexNetSeal(CUP)):
        diag = model.diagnose(g, pts, np.repeat(UP, 300, 0), tid)
        np.testing.assert_array_equal(model.evaluate(g, pts, np.repeat(UP, 300, 0), tid), diag.ok)
        assert 0 < diag.ok.sum() < 300


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([0, 1, 2, 3, 4, 5]))
def test_rotated_flat_box_still_seals(seed, face):
    rot = Rotation.random(random_state=seed).as_matrix()
    box = trimesh.creation.box((0.08, 0.07, 0.06))
    T = np.eye(4)
    T[:3, :3] = rot
    T[:3, 3] = [0.0, 0.0, 0.5]
    box.apply_transform(T)
    axis, sign = face // 2, 1.0 if face % 2 == 0 else -1.0
    n_local = np.zeros(3)
    n_local[axis] = sign
    half = np.array([0.04, 0.035, 0.03])
    normal = rot @ n_local
    point = T[:3, 3] + rot @ (n_local * half)
    g = SceneGeometry.from_meshes([box], ground=False)
    for model in (SpiderWebSeal(CUP), DexNetSeal(CUP)):
        assert model.evaluate(g, point[None], normal[None], [1])[0]
