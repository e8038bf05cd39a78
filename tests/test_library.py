"""Built-in object library, complexity levels and the folder importer."""

from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from simmees.assets import ObjectLibrary
from simmees.assets import primitives as P
from simmees.assets.materials import MATERIALS


@pytest.fixture(scope="module")
def lib() -> ObjectLibrary:
    return ObjectLibrary.builtin()


def test_counts_categories_levels(lib):
    assert len(lib) >= 1550
    assert len(lib.categories) >= 30
    levels = np.bincount([a.level for a in lib], minlength=4)[1:]
    assert (levels / len(lib) >= 0.15).all(), levels
    assert all(lib[i].object_id == i for i in range(len(lib)))
    assert lib.category_id(lib.categories[0]) == 1
    assert all(a.material in MATERIALS and a.density > 0 for a in lib)


def test_memoised_and_picklable(lib):
    assert ObjectLibrary.builtin() is lib
    a = pickle.loads(pickle.dumps(lib.by_name("mug_000")))
    assert a.mesh.is_volume and a.name == "mug_000"


def test_fingerprint_same_in_another_process(lib):
    code = "from simmees.assets import ObjectLibrary; print(ObjectLibrary.builtin().fingerprint)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == lib.fingerprint


def test_sample_meshes_in_metres_centred(lib):
    rng = np.random.default_rng(0)
    for i in rng.choice(len(lib), 50, replace=False):
        a = lib[int(i)]
        m = a.mesh
        assert 0.02 <= m.extents.max() <= 0.26, (a.name, m.extents)
        com = m.center_mass if m.is_volume else m.convex_hull.center_mass
        assert np.linalg.norm(com) < 1e-6 * max(1.0, 1e3 * m.extents.max()), a.name
        if a.source.startswith("procedural:"):
            assert m.is_watertight and m.is_volume, a.name
        assert a.mass > 0
        assert a.volume == pytest.approx(m.volume if m.is_volume else m.convex_hull.volume)


def test_primitives_are_level_1_and_adversarial_mostly_3(lib):
    prim = [a.level for a in lib if a.nominal_level == 1]
    adv = [a.level for a in lib if a.nominal_level == 3]
    assert np.mean(np.array(prim) == 1) > 0.95
    assert np.mean(np.array(adv) == 3) > 0.5


@settings(max_examples=25, deadline=None)
@given(
    family=st.sampled_from(sorted(P.FAMILIES)),
    seed=st.integers(0, 2**31 - 1),
)
def test_primitive_families_valid(family, seed):
    params = P._draw(family, np.random.default_rng(seed))
    m = P.make(family, **params)
    assert m.is_watertight and m.is_volume
    assert 0.01 <= m.extents.max() <= 0.25
    assert np.allclose(m.center_mass, 0.0, atol=1e-9)


def _write(path, mesh):
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path)


def test_from_folder_good_and_bad(tmp_path):
    _write(tmp_path / "mugs" / "a.obj", trimesh.creation.box((0.05, 0.04, 0.03)))
    _write(tmp_path / "mugs" / "b.stl", trimesh.creation.icosphere(radius=0.03))
    open_box = trimesh.creation.box((0.06, 0.06, 0.06))
    open_box.update_faces(np.arange(len(open_box.faces) - 2))
    _write(tmp_path / "boxes" / "open.ply", open_box)
    _write(tmp_path / "bad" / "huge.obj", trimesh.creation.box((50.0, 40.0, 30.0)))
    _write(tmp_path / "bad" / "tiny.obj", trimesh.creation.box((0.001, 0.001, 0.001)))
    (tmp_path / "bad" / "junk.obj").write_text("this is not a mesh\n")
    (tmp_path / "bad" / "empty.stl").write_bytes(b"")
    flat = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]],
                           [[0, 1, 2], [1, 3, 2]])
    _write(tmp_path / "bad" / "flat.obj", flat)
    lib = ObjectLibrary.from_folder(tmp_path, density=500.0)
    assert sorted(a.name for a in lib) == ["boxes/open", "mugs/a", "mugs/b"]
    assert set(lib.categories) == {"boxes", "mugs"}
    errs = "\n".join(lib.import_errors)
    assert len(lib.import_errors) == 5, errs
    assert "huge.obj: too large" in errs and "scale=0.001" in errs
    assert "tiny.obj: too small" in errs
    assert "flat.obj: zero volume" in errs
    assert "junk.obj" in errs and "empty.stl" in errs
    open_asset = lib.by_name("boxes/open")
    assert open_asset.volume == pytest.approx(0.06**3, rel=1e-6)
    assert lib.by_name("mugs/a").mass == pytest.approx(500.0 * 0.05 * 0.04 * 0.03)


def test_from_folder_nothing_importable(tmp_path):
    (tmp_path / "junk.obj").write_text("nope\n")
    with pytest.raises(ValueError, match="junk.obj"):
        ObjectLibrary.from_folder(tmp_path)


def test_import_objects_scale_and_filename_categories(tmp_path):
    from simmees.assets.importer import import_objects

    src = tmp_path / "src"
    _write(src / "mug_01.stl", trimesh.creation.box((50.0, 40.0, 30.0)))  # millimetres
    (src / "broken.obj").parent.mkdir(parents=True, exist_ok=True)
    (src / "broken.obj").write_text("garbage\n")
    report = import_objects(src, tmp_path / "dst", scale=0.001)
    assert len(report.imported) == 1 and len(report.errors) == 1
    lib = ObjectLibrary.from_folder(tmp_path / "dst", category_from="filename")
    assert lib.categories == ["mug"]
    assert lib[0].mesh.extents.max() == pytest.approx(0.05)


def test_cold_parallel_build_works_from_a_script_without_main_guard(tmp_path):
    """A spawn pool would re-import an unguarded __main__ and crash (found in a user script)."""
    import os
    import subprocess
    import sys

    script = tmp_path / "user_script.py"
    script.write_text(
        "from simmees.assets import library as L\n"
        "meta = L.builtin_metadata(L.builtin_recipes()[:6], workers=2)\n"
        "print(len(meta))\n"
    )
    env = dict(os.environ, SIMMEES_CACHE=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "6"
    assert "bootstrapping phase" not in out.stderr


def test_fingerprint_follows_the_collision_shape_settings(lib, monkeypatch):
    """Other collision-shape settings make other trials: the fingerprint (which fixes a
    dataset) changes with them (before: it did not, so a dataset resumed across a shape change
    mixed piles and trials of two shapes)."""
    from simmees.assets import decomposition

    before = lib.fingerprint
    monkeypatch.setattr(decomposition, "PARAMS_KEY", "0" * 8)
    assert lib.fingerprint != before
    monkeypatch.undo()
    assert lib.fingerprint == before
