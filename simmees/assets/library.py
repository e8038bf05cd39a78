"""The object library: named, categorised, levelled meshes with materials.

An :class:`ObjectAsset` is cheap to hold: its mesh is built (or read) on first access and kept.
Every mesh is in metres with its origin at its centre of mass (the body frame pybullet uses).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import trimesh

from simmees._io import write_json_atomic
from simmees.assets.asset import ObjectAsset
from simmees.assets.cache import cache_dir
from simmees.assets.importer import assets_from_folder
from simmees.assets.recipe import ObjectRecipe, finalize_mesh

log = logging.getLogger(__name__)

__all__ = [
    "BUILTIN_SEED",
    "ObjectAsset",
    "ObjectLibrary",
    "ObjectRecipe",
    "builtin_metadata",
    "builtin_recipes",
    "cache_dir",
    "finalize_mesh",
    "LibraryError",
    "load_library",
    "recipe_metadata",
]


class ObjectLibrary(Sequence[ObjectAsset]):
    """An ordered, indexable collection of :class:`ObjectAsset`.

    ``len(lib)``, ``lib[i]`` (``lib[i].object_id == i``), iteration, and ``lib.by_name(name)``.
    Semantic (category) ids are 1..C in sorted category order; 0 is the ground/background.
    """

    def __init__(self, assets: Sequence[ObjectAsset], name: str = "custom") -> None:
        self.name = name
        self._assets = list(assets)
        for i, asset in enumerate(self._assets):
            if asset.object_id != i:
                raise ValueError(f"asset {asset.name!r} has object_id {asset.object_id}, not {i}")
        names = [a.name for a in self._assets]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})[:5]
            raise ValueError(f"duplicate object names in library: {dup}")
        self._by_name = {a.name: a for a in self._assets}
        self.categories: list[str] = sorted({a.category for a in self._assets})
        self._category_ids = {c: i + 1 for i, c in enumerate(self.categories)}
        #: per-file problems met while importing (``from_folder``): "path: reason"
        self.import_errors: list[str] = []

    def __len__(self) -> int:
        return len(self._assets)

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            return self._assets[index]
        return self._assets[int(index)]

    def __iter__(self) -> Iterator[ObjectAsset]:
        return iter(self._assets)

    def __repr__(self) -> str:
        levels = np.bincount([a.level for a in self._assets], minlength=4)[1:]
        return (
            f"ObjectLibrary({self.name!r}, {len(self)} objects, {len(self.categories)} categories, "
            f"levels 1/2/3 = {levels[0]}/{levels[1]}/{levels[2]})"
        )

    def by_name(self, name: str) -> ObjectAsset:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no object named {name!r} in library {self.name!r}") from None

    def category_id(self, category: str) -> int:
        """Semantic id (1..C) of a category name."""
        return self._category_ids[category]

    @property
    def fingerprint(self) -> str:
        """sha256 (hex, 16 chars) over every asset's identity and material and the settings
        that make the simulator's collision shapes (a shape change alters every trial, so a
        dataset is never resumed or re-simulated with other shapes): fixes a dataset."""
        from simmees.assets import decomposition

        h = hashlib.sha256(f"collision shapes {decomposition.PARAMS_KEY}\n".encode())
        for a in self._assets:
            h.update(
                f"{a.object_id}|{a.name}|{a.category}|{a.level}|{a.density:.6g}|"
                f"{a.friction_scale:.6g}|{a.source}\n".encode()
            )
        return h.hexdigest()[:16]

    @classmethod
    def builtin(cls) -> ObjectLibrary:
        """The built-in library (>= 1,550 objects, 3 levels; see docs/objects.md), memoised per
        process.  Per-object metadata (level, complexity, volume) is cached as JSON under
        ``cache_dir()/library``; a cold build makes every mesh once, in parallel."""
        return _builtin_library()

    @classmethod
    def from_folder(cls, path: str | os.PathLike, density: float | None = None,
                    category_from: str = "folder", scale: float = 1.0,
                    material: str | None = None) -> ObjectLibrary:
        """A library from the OBJ/STL/PLY/GLB files under ``path``; see
        :func:`simmees.assets.importer.assets_from_folder` (bad files go to ``import_errors``)."""
        assets, errors = assets_from_folder(path, density=density, category_from=category_from,
                                            scale=scale, material=material)
        lib = cls(assets, name=Path(path).name)
        lib.import_errors = errors
        return lib

    @classmethod
    def from_meshes(
        cls,
        meshes: Sequence[trimesh.Trimesh],
        names: Sequence[str] | None = None,
        categories: Sequence[str] | None = None,
        levels: Sequence[int] | None = None,
        density: float = 1000.0,
        name: str = "custom",
    ) -> ObjectLibrary:
        """A library from in-memory meshes (metres); each is re-centred on its centre of mass.
        A mesh of more than :data:`~simmees.assets.importer.MAX_FACES` triangles is refused."""
        from simmees.assets.importer import check_face_count

        assets = []
        for i, mesh in enumerate(meshes):
            check_face_count(mesh, names[i] if names else f"mesh {i}")
            m = mesh.copy()
            center = m.center_mass if m.is_volume else m.bounds.mean(axis=0)
            m.apply_translation(-center)
            assets.append(
                ObjectAsset(
                    object_id=i,
                    name=names[i] if names else f"object_{i:04d}",
                    category=categories[i] if categories else "custom",
                    level=int(levels[i]) if levels else 1,
                    density=float(density),
                    source=f"memory:{i}",
                    _mesh=m,
                )
            )
        return cls(assets, name=name)


# --------------------------------------------------------------------------- built-in library
#: the fixed seed of the built-in library's recipes (never change: it fixes every dataset)
class LibraryError(ValueError):
    """A library spec that names no library: one line naming it and the valid forms."""


def load_library(spec: str | os.PathLike) -> ObjectLibrary:
    """The object library a config names: ``"builtin"`` (:meth:`ObjectLibrary.builtin`) or a
    folder of meshes (:meth:`ObjectLibrary.from_folder`); :class:`LibraryError` otherwise."""
    if str(spec) == "builtin":
        return ObjectLibrary.builtin()
    path = Path(spec).expanduser()
    if not path.is_dir():
        raise LibraryError(f"object library {str(spec)!r} is neither 'builtin' nor a folder of "
                           "meshes; set `library` to one of them")
    return ObjectLibrary.from_folder(path)


BUILTIN_SEED = 20_240_601
_BUILTIN: dict[str, ObjectLibrary] = {}
#: keep every n-th of pybullet_data's 1,000 random blobs (one category among many, not most)
BLOB_STRIDE = 6


def builtin_recipes() -> list[ObjectRecipe]:
    """Every built-in recipe, in library order: primitives, everyday, pybullet_data (every
    ``BLOB_STRIDE``-th random blob), adversarial, household. Cheap (no mesh is built);
    deterministic for a given pybullet_data."""
    from simmees.assets import adversarial, everyday, household, primitives, pybullet_meshes

    seeds = np.random.SeedSequence(BUILTIN_SEED).spawn(5)
    rngs = [np.random.default_rng(s) for s in seeds]
    return (
        primitives.recipes(rngs[0])
        + everyday.recipes(rngs[1])
        + pybullet_meshes.recipes(rngs[2], blob_stride=BLOB_STRIDE)
        + adversarial.recipes(rngs[3])
        + household.recipes(rngs[4])
    )


def recipe_metadata(recipe: ObjectRecipe) -> dict:
    """Build ``recipe``'s mesh once and measure it: complexity terms, volume (m^3), extents (m),
    watertightness; ``{"error": ...}`` when the mesh cannot be built."""
    from simmees.assets.complexity import mesh_complexity

    try:
        mesh = recipe.factory()
        if len(mesh.faces) == 0:
            raise ValueError("empty mesh")
        cx = mesh_complexity(mesh)
        volume = float(mesh.volume) if mesh.is_volume else float(mesh.convex_hull.volume)
    except Exception as exc:  # noqa: BLE001 - a source mesh that fails is skipped, and logged
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {
        "complexity": cx.as_dict(),
        "volume": volume,
        "extents": [float(e) for e in mesh.extents],
        "watertight": bool(mesh.is_watertight),
    }


def _metadata_key(recipes: Sequence[ObjectRecipe]) -> str:
    import pybullet_data

    import simmees
    from simmees.assets.complexity import MEASURE_VERSION

    h = hashlib.sha256(
        f"{simmees.__version__}|{MEASURE_VERSION}|{trimesh.__version__}|"
        f"{pybullet_data.getDataPath()}\n".encode()
    )
    for r in recipes:
        h.update(f"{r.name}|{r.category}|{r.material}|{r.source}\n".encode())
    return h.hexdigest()[:16]


#: set in the helper interpreter that builds the metadata cache (it may use a process pool)
_IN_BUILDER = False


def builtin_metadata(recipes: Sequence[ObjectRecipe], workers: int | None = None) -> dict:
    """``{name: recipe_metadata(...)}`` for ``recipes``, read from or written to the JSON cache
    ``cache_dir()/library/builtin-<key>.json`` (key: recipes + package versions).  A cold build
    uses ``workers`` processes (default: CPU count, at most 8; ``$SIMMEES_WORKERS`` overrides)."""
    path = cache_dir() / "library" / f"builtin-{_metadata_key(recipes)}.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            log.warning("unreadable library cache %s (%s); rebuilding", path, exc)
    t0 = time.perf_counter()
    if workers is None:
        workers = int(os.environ.get("SIMMEES_WORKERS", 0)) or min(8, os.cpu_count() or 1)
    if workers > 1 and not _IN_BUILDER:
        # A spawn pool re-imports the caller's __main__, which breaks scripts and notebooks
        # without an ``if __name__ == "__main__"`` guard: build in a fresh interpreter instead.
        import subprocess
        import sys

        code = (
            "import json, sys; import simmees.assets.library as L; L._IN_BUILDER = True; "
            "names = json.load(sys.stdin); rs = {r.name: r for r in L.builtin_recipes()}; "
            f"L.builtin_metadata([rs[n] for n in names], workers={workers})"
        )
        done = subprocess.run([sys.executable, "-c", code], check=False, text=True,
                              input=json.dumps([r.name for r in recipes]))
        if done.returncode == 0 and path.is_file():
            return json.loads(path.read_text())
        log.warning("parallel library build failed (exit %s); building serially", done.returncode)
        workers = 1
    if workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
            metas = list(ex.map(recipe_metadata, recipes, chunksize=16))
    else:
        metas = [recipe_metadata(r) for r in recipes]
    meta = {r.name: m for r, m in zip(recipes, metas, strict=True)}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, meta, sort_keys=True)
    log.info("built library metadata for %d objects in %.1f s -> %s", len(meta),
             time.perf_counter() - t0, path)
    return meta


def _builtin_library() -> ObjectLibrary:
    if "builtin" in _BUILTIN:
        return _BUILTIN["builtin"]
    from simmees.assets.complexity import level_from_score
    from simmees.assets.density import category_density
    from simmees.assets.materials import get_material

    recipes = builtin_recipes()
    meta = builtin_metadata(recipes)
    assets: list[ObjectAsset] = []
    for r in recipes:
        m = meta.get(r.name, {"error": "missing from metadata"})
        if "error" in m:
            # debug, not info: pybullet_data ships one empty blob, named on every load before
            log.debug("built-in object %s skipped: %s", r.name, m["error"])
            continue
        mat = get_material(r.material)
        score = float(m["complexity"]["score"])
        assets.append(
            ObjectAsset(
                object_id=len(assets),
                name=r.name,
                category=r.category,
                level=level_from_score(score),
                density=category_density(r.category, mat.name),
                material=mat.name,
                nominal_level=r.nominal_level,
                complexity=score,
                friction_scale=mat.friction_scale,
                source=r.source,
                mesh_factory=r.factory,
                pieces_factory=r.pieces_factory,
                _volume=float(m["volume"]),
            )
        )
    lib = ObjectLibrary(assets, name="builtin")
    _BUILTIN["builtin"] = lib
    return lib
