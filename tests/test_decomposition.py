"""Convex decompositions: cached on disk, convex, close to the true mesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simmees.assets import ObjectLibrary
from simmees.assets import decomposition as D


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SIMMEES_CACHE", str(tmp_path))
    return tmp_path


_LIB: list[ObjectLibrary] = []


def _lib() -> ObjectLibrary:
    # built (or read) with the default cache, not a test's empty one
    return _LIB[0]


@pytest.fixture(autouse=True, scope="module")
def _builtin():
    _LIB.append(ObjectLibrary.builtin())


def test_convex_object_stores_hull_without_vhacd(cache, monkeypatch):
    a = _lib().by_name("box_000")
    monkeypatch.setattr(D, "run_vhacd", lambda *a, **k: pytest.fail("vhacd called"))
    path = D.decomposition_path(a)
    assert path.parent == cache / "vhacd" and path.name == f"{a.mesh_hash}-{D.PARAMS_KEY}.obj"
    pieces = D.convex_pieces(a)
    assert len(pieces) == 1
    assert pieces[0].volume == pytest.approx(a.mesh.volume, rel=1e-6)


def test_concave_object_cached_and_faithful(cache, monkeypatch):
    a = _lib().by_name("mug_000")
    calls = []
    real = D.tight_pieces
    monkeypatch.setattr(D, "tight_pieces", lambda m, *a, **k: calls.append(1) or real(m, *a, **k))
    p1 = D.decomposition_path(a)
    p2 = D.decomposition_path(a)
    assert p1 == p2 and len(calls) == 1
    pieces = D.convex_pieces(a)
    assert len(pieces) > 1
    for piece in pieces:
        assert piece.is_convex or np.isclose(piece.volume, piece.convex_hull.volume, rtol=1e-6)
    q = trimesh.util.concatenate(pieces).sample(1500, seed=0)
    d = np.abs(trimesh.proximity.signed_distance(a.mesh, q))
    # V-HACD alone filled the mug's hollow between its 3-4 mm walls and the handle hole
    # (measured p90: 11 mm); the surface pieces stay within a few mm (measured p90: ~4 mm)
    assert np.percentile(d, 90) < 0.006
    import pybullet as p

    cid = p.connect(p.DIRECT)
    try:
        shape = p.createCollisionShape(p.GEOM_MESH, fileName=str(p1), physicsClientId=cid)
        assert shape >= 0
    finally:
        p.disconnect(cid)


@pytest.mark.parametrize("name", ["frying_pan_000", "bowl_000", "mug_000"])
def test_thin_walled_collision_shape_close_to_mesh(cache, name):
    """A pan, a bowl and a mug: the collision shape adds at most a few mm over the true surface
    and misses none of the material. V-HACD alone (the previous shapes) filled them: 19, 8 and
    11 mm added (a frying pan of 27 cm³ of metal had ~600 cm³ of pieces)."""
    a = _lib().by_name(name)
    added, missed = D.shape_error(a.mesh, D.convex_pieces(a))
    assert added < 0.003, added
    assert missed < 0.0005, missed
    # merged (measured: 32 pieces, 1.2-2.3 mm added); unmerged they had 72-160 pieces
    assert len(D.convex_pieces(a)) <= D.MAX_PIECES


def test_merging_keeps_small_concave_objects_concave(cache):
    """Objects already under MAX_PIECES are merged only where it is free: a fork keeps its
    tines apart (merging on to the 1 mm error budget made it one hull, 0.8 mm added on
    average but the gaps between the tines filled)."""
    a = _lib().by_name("fork_000")
    pieces = D.convex_pieces(a)
    added, _ = D.shape_error(a.mesh, pieces, seed=1)
    assert len(pieces) >= 3 and added < 0.0003, (len(pieces), added)


def _box(size, centre) -> trimesh.Trimesh:
    b = trimesh.creation.box(size)
    b.apply_translation(centre)
    return b


def test_merge_pieces_joins_what_costs_no_shape():
    """Two halves of a box merge into the box (nothing added); an L of two boxes stays two
    pieces (their joint hull would add the corner) unless the piece cap forces it, and then
    the corner is the added shape; merging never loses material."""
    box = _box((0.1, 0.1, 0.1), (0, 0, 0))
    halves = [_box((0.05, 0.1, 0.1), (-0.025, 0, 0)), _box((0.05, 0.1, 0.1), (0.025, 0, 0))]
    merged = D.merge_pieces(box, halves)
    assert len(merged) == 1
    assert merged[0].volume == pytest.approx(box.volume, rel=1e-6)

    arm_x = _box((0.1, 0.02, 0.02), (0.05, 0.01, 0))
    arm_y = _box((0.02, 0.1, 0.02), (0.01, 0.05, 0))
    ell = trimesh.boolean.union([arm_x, arm_y], engine="manifold")
    assert len(D.merge_pieces(ell, [arm_x, arm_y])) == 2
    forced = D.merge_pieces(ell, [arm_x, arm_y], max_pieces=1)
    assert len(forced) == 1
    added, missed = D.shape_error(ell, forced)
    # the hull of the L fills the triangle between its arms, 0.08 x 0.08 / 2 x 0.02 m
    assert added * 0.5 * ell.area == pytest.approx(0.08 * 0.08 / 2 * 0.02, rel=0.1)
    assert missed < 1e-4


def test_shape_error_measures_fill_and_loss():
    """An exact decomposition has no error; the hull of a bowl adds its hollow; half a box
    misses half the box."""
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    added, missed = D.shape_error(box, [box])
    assert added < 1e-4 and missed < 1e-4
    half = trimesh.creation.box((0.05, 0.1, 0.1))
    half.apply_translation((-0.025, 0, 0))
    added, missed = D.shape_error(box, [half])
    assert added < 1e-4
    # half the volume (5e-4 m³) over half the area (0.03 m²): ~1.7 cm
    assert missed == pytest.approx(5e-4 / 0.03, rel=0.05)
    bowl = _lib().by_name("bowl_000").mesh
    assert D.shape_error(bowl, [bowl.convex_hull])[0] > 0.01


def test_open_mesh_keeps_vhacd(monkeypatch):
    """No inside to measure (not a closed volume): V-HACD, no surface pieces."""
    m = trimesh.creation.box((0.1, 0.05, 0.02))
    m.update_faces(np.arange(len(m.faces)) != 0)
    assert not m.is_volume
    monkeypatch.setattr(D, "surface_pieces", lambda *a, **k: pytest.fail("surface pieces"))
    assert D.tight_pieces(m)


def start_depths(name: str, n: int = 60) -> np.ndarray:
    """(n,) deepest finger penetration (m, negative = inside) into the simulated collision shape
    of the first ``n`` Fetch candidates that the analytic check passes on the true mesh of
    ``name`` lying on the ground, jaws open at the grasp pose (0 = clear)."""
    import pybullet as pb

    from simmees.assets.end_effectors import get_end_effector
    from simmees.config import CandidateConfig
    from simmees.generation.analytic.candidates import sample_candidates
    from simmees.generation.analytic.collision import check_gripper_collision
    from simmees.generation.analytic.geometry import SceneGeometry
    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene import Scene, SceneInstance
    from simmees.generation.scene.world import build_world

    lib = _lib()
    a = lib.by_name(name)
    T = np.eye(4)
    T[2, 3] = -a.mesh.bounds[0][2] + 1e-4
    scene = Scene(0, 0, [SceneInstance(1, a.object_id, a.name, a.category, 0, a.level, 1.0,
                                       0.2, 0.5, T)], lib.fingerprint)
    geo = SceneGeometry.from_scene(scene, lib)
    points, face = trimesh.sample.sample_surface_even(geo.mesh(1), 4000, seed=0)
    normals = geo.mesh(1).face_normals[face]
    fetch = get_end_effector("fetch")
    # the full-turn rotations these bounds were measured with (the subject is the shapes)
    cc = CandidateConfig(grasp_points_per_object=200, grasp_rotations=8, grasp_standoffs=2,
                         grasp_rotation_symmetry=1)
    cand = sample_candidates(points, normals, np.ones(len(points), np.int32), fetch, cc,
                             np.random.default_rng(0))
    free = check_gripper_collision(geo, fetch, cand.poses, cand.widths, cand.depths,
                                   target_ids=cand.instance_ids)
    idx = np.flatnonzero(free)[:n]
    assert len(idx) >= min(n, 20)
    client, _ = connect()
    try:
        world = build_world(client, scene, lib)
        g = GripperBody(client, fetch)
        deep = []
        for i in idx:
            P = cand.poses[i].copy()
            P[:3, 3] += P[:3, 0] * cand.depths[i]     # body frame: fingertips at x = 0
            g.place(P, float(cand.widths[i]))
            d = [c[8] for link in g.fingers
                 for c in pb.getClosestPoints(g.body, world.bodies[1], 0.0, linkIndexA=link,
                                              physicsClientId=client)]
            deep.append(min(d, default=0.0))
    finally:
        disconnect(client)
    return np.array(deep)


@pytest.mark.parametrize("name", ["frying_pan_000", "bowl_000"])
def test_jaws_passing_analytic_check_start_clear_of_collision_shape(cache, name):
    """Fetch candidates on a pan / bowl lying on the ground that the analytic check passes on
    the true mesh: with the jaws open at the grasp pose, no finger starts more than 4.5 mm
    inside the simulated collision shape and at most 1 in 4 more than 2 mm (measured with the
    pieces merged to 32: pan 12 of 60, bowl 8 of 32, deepest 4.1 mm; unmerged, 72-160 pieces:
    8 of 60 and 4 of 32, deepest 3.2 mm). With V-HACD's shapes 48 of 60 pan and 14 of 32 bowl
    candidates started more than 2 mm inside, 38 and 10 more than 5 mm (deepest 24 mm)."""
    deep = start_depths(name)
    assert deep.min() > -0.0045, np.sort(deep)[:5]
    assert np.sum(deep < -0.002) <= len(deep) / 4, np.sort(deep)[:10]
