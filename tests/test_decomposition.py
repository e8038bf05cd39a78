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
    real = D.run_vhacd
    monkeypatch.setattr(D, "run_vhacd", lambda m, **k: calls.append(1) or real(m, **k))
    p1 = D.decomposition_path(a)
    p2 = D.decomposition_path(a)
    assert p1 == p2 and len(calls) == 1
    pieces = D.convex_pieces(a)
    assert len(pieces) > 1
    for piece in pieces:
        assert piece.is_convex or np.isclose(piece.volume, piece.convex_hull.volume, rtol=1e-6)
    q = trimesh.util.concatenate(pieces).sample(1500, seed=0)
    d = np.abs(trimesh.proximity.signed_distance(a.mesh, q))
    # V-HACD's voxels (~4 mm at this resolution) partly fill the mug's 3-4 mm walls and
    # handle hole: the pieces stay within ~1 cm of the true surface (measured p90: 11 mm)
    assert np.percentile(d, 90) < 0.012
    import pybullet as p

    cid = p.connect(p.DIRECT)
    try:
        shape = p.createCollisionShape(p.GEOM_MESH, fileName=str(p1), physicsClientId=cid)
        assert shape >= 0
    finally:
        p.disconnect(cid)
