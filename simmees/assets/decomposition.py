"""Convex decompositions of library objects for pybullet dynamics, cached on disk.

:func:`decomposition_path` returns a multi-object OBJ (``o piece_0`` ... in the object frame,
metres, unscaled) that ``p.createCollisionShape(p.GEOM_MESH, fileName=..., meshScale=...)``
loads as a compound of convex hulls, like pybullet_data's ``duck_vhacd.obj``.  It is computed
with V-HACD 4 (``vhacdx``) on first use and stored as
``cache_dir()/vhacd/<mesh_hash>-<params key>.obj``
(written to a temporary name, then renamed), so later runs and other processes pay nothing.
Nearly convex meshes (volume / hull volume > ``CONVEX_RATIO``) skip V-HACD and store their hull;
objects made of convex pieces (``asset.pieces_factory``, e.g. pybullet_data's random blobs) store
those pieces, an exact decomposition.

Closed concave meshes get *surface pieces* first (:func:`surface_pieces`): the faces clustered
in space, each cluster's hull taken over its surface points and the points halfway to the
opposite wall. V-HACD at the resolution we can afford makes thin-walled and hollow objects much
*fuller* than they are (its voxels are coarser than a 3 mm wall and each of its 16 pieces spans
the hollow between the walls it covers: a frying pan's pieces fill the pan, 19 mm of shape over
its true surface on average) and loses volume on others (a toy brick keeps a third of its
material); finer V-HACD settings do not get there (docs/objects.md, measured). A shape the true
mesh does not have is a label-honesty problem: a jaw that the analytic check on the true mesh
lets through starts inside the simulated object. Every candidate decomposition is measured
(:func:`shape_error`: the volume it adds outside the mesh and the volume of the mesh it misses,
each per unit of half the surface area, i.e. a mean thickness) and the first one within
:data:`MAX_SHAPE_ERROR` is kept, else the least wrong; open meshes (no inside to measure) keep
V-HACD. The kept surface pieces are then merged (:func:`merge_pieces`: neighbouring pieces
replaced by their joint hull where that adds the least shape) down to :data:`MAX_PIECES`, because
the simulator pays per piece near every contact: up to 160 pieces per object made the dynamics
trials 2-5x slower than V-HACD's 16 (docs/objects.md, docs/scale.md).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np
import trimesh

from simmees.assets.asset import ObjectAsset
from simmees.assets.cache import cache_dir

log = logging.getLogger(__name__)

__all__ = [
    "CONVEX_RATIO", "FREE_MERGE", "MAX_PIECES", "MAX_SHAPE_ERROR", "MAX_SURFACE_PIECES",
    "PARAMS_KEY", "SURFACE_SIZES", "VHACD_PARAMS", "convex_pieces", "decomposition_path",
    "merge_pieces", "run_vhacd", "shape_error", "surface_pieces", "tight_pieces",
]

CONVEX_RATIO = 0.99
#: V-HACD 4 (``vhacdx``) settings: 0.1-2 s per object on one core, pieces within a few mm of
#: the true surface (p95). pybullet's bundled V-HACD 2 ignores its resolution setting and takes
#: 10-110 s on thin or ring-shaped objects, so it is not used.
VHACD_PARAMS: dict[str, float | int | bool | str] = {
    "maxConvexHulls": 16,
    "resolution": 20_000,
    "minimumVolumePercentErrorAllowed": 2.0,
    "maxRecursionDepth": 10,
    # shrink-wrapping pulls the pieces inside thin plates and gears (half their volume lost)
    "shrinkWrap": False,
    "fillMode": "flood",
    "maxNumVerticesPerCH": 64,
    "asyncACD": False,  # single-threaded: the same pieces on every machine
    "minEdgeLength": 2,
    "findBestPlane": False,
}
#: cluster sizes (m) of the :func:`surface_pieces` tried in turn, coarse (fewer pieces) first
SURFACE_SIZES = (0.03, 0.02, 0.015)
#: the most pieces :func:`surface_pieces` makes (bounds the simulator's cost per object)
MAX_SURFACE_PIECES = 160
#: a decomposition whose :func:`shape_error` (added + missed, m) is within this is kept at once
MAX_SHAPE_ERROR = 0.001
#: the most convex pieces a stored decomposition has (:func:`merge_pieces`): the simulator's cost
#: per contact grows with the pieces near it (up to 160 surface pieces made trials 2-5x slower
#: than V-HACD's 16, docs/objects.md)
MAX_PIECES = 32
#: below :data:`MAX_PIECES` a merge is made only if it changes :func:`shape_error` by at most
#: this (m): free merges (two halves of one convex part), never a filled gap between a fork's
#: tines, which costs little averaged over the object's area but is a wrong shape where it is
FREE_MERGE = 2e-5
#: part of every cache file name: changing the settings never reuses an old decomposition
PARAMS_KEY = hashlib.sha256(json.dumps(
    [VHACD_PARAMS, SURFACE_SIZES, MAX_SURFACE_PIECES, MAX_SHAPE_ERROR, MAX_PIECES, FREE_MERGE,
     "surface-3"],
    sort_keys=True).encode()
).hexdigest()[:8]


def _inside(pts: np.ndarray, pieces: list[trimesh.Trimesh]) -> np.ndarray:
    """(N,) bool: which of ``pts`` (N, 3) lie in at least one convex piece (its face planes)."""
    inside = np.zeros(len(pts), dtype=bool)
    for p in pieces:
        normals = np.asarray(p.face_normals)
        offsets = np.einsum("ij,ij->i", normals, np.asarray(p.vertices)[p.faces[:, 0]])
        sel = np.flatnonzero(~inside & np.all((pts >= p.bounds[0]) & (pts <= p.bounds[1]), axis=1))
        if len(sel):
            inside[sel[np.all(pts[sel] @ normals.T <= offsets[None, :] + 1e-9, axis=1)]] = True
    return inside


def shape_error(mesh: trimesh.Trimesh, pieces: list[trimesh.Trimesh], n: int = 40_000,
                seed: int = 0) -> tuple[float, float]:
    """How far the union of convex ``pieces`` is from the closed ``mesh`` (same frame, metres):
    (volume of the pieces outside the mesh, volume of the mesh outside every piece), each over
    half the mesh's surface area — the mean thickness (m) the collision shape adds over the
    true surface and the mean thickness it misses. Monte Carlo over ``n`` seeded points in the
    bounding box of both; 0 for an exact decomposition, a frying pan whose pieces fill the pan
    ~0.02 m added."""
    lo = np.min([mesh.bounds[0], *(p.bounds[0] for p in pieces)], axis=0)
    hi = np.max([mesh.bounds[1], *(p.bounds[1] for p in pieces)], axis=0)
    pts = np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))
    in_mesh, in_pieces = mesh.contains(pts), _inside(pts, pieces)
    per_point = float(np.prod(hi - lo)) / n / (0.5 * float(mesh.area))
    return (float(np.sum(in_pieces & ~in_mesh)) * per_point,
            float(np.sum(in_mesh & ~in_pieces)) * per_point)


class _PointGrid:
    """Seeded points (N, 3) bucketed in a cells³ grid over their box, for box queries."""

    def __init__(self, pts: np.ndarray, lo: np.ndarray, hi: np.ndarray, cells: int = 24):
        self.lo, self.size, self.cells = lo, (hi - lo) / cells + 1e-12, cells
        idx = np.clip(((pts - lo) / self.size).astype(np.int64), 0, cells - 1)
        key = (idx[:, 0] * cells + idx[:, 1]) * cells + idx[:, 2]
        self.order = np.argsort(key, kind="stable")
        self.starts = np.searchsorted(key[self.order], np.arange(cells**3 + 1))

    def query(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Indices of the points whose cells meet the box [lo, hi] (a superset of those in it)."""
        c = self.cells
        a = np.clip(((lo - self.lo) / self.size).astype(np.int64), 0, c - 1)
        b = np.clip(((hi - self.lo) / self.size).astype(np.int64), 0, c - 1)
        rows = [self.order[self.starts[k + a[2]]:self.starts[k + b[2] + 1]]
                for k in ((i * c + j) * c for i in range(a[0], b[0] + 1)
                          for j in range(a[1], b[1] + 1))]
        return np.concatenate(rows)


def merge_pieces(mesh: trimesh.Trimesh, pieces: list[trimesh.Trimesh],
                 max_pieces: int = MAX_PIECES, max_error: float = MAX_SHAPE_ERROR,
                 free: float = FREE_MERGE, n: int = 20_000, seed: int = 0,
                 neighbours: int = 8) -> list[trimesh.Trimesh]:
    """Fewer convex pieces for the closed ``mesh``: pairs of ``pieces`` replaced by their joint
    hull, cheapest first, until at most ``max_pieces`` remain, and on below that while each
    merge changes the decomposition's :func:`shape_error` (added + missed, m) by at most
    ``free`` and the error stays within ``max_error``.

    The cost of a merge is the volume its hull adds outside the mesh minus the mesh volume it
    newly covers, per unit of half the surface area (the change of :func:`shape_error`),
    counted on ``n`` seeded points in the bounding box; a piece is paired with its
    ``neighbours`` nearest by centre. Merging never loses material (a hull holds both pieces),
    and pieces merged across a wall or a solid are thicker than the half-wall surface pieces.
    Returns the pieces as convex meshes (metres, the mesh's frame); ``pieces`` unchanged when
    there are no more than ``max_pieces`` and no merge is free enough."""
    import heapq
    import itertools

    from scipy.spatial import ConvexHull

    lo = np.min([mesh.bounds[0], *(p.bounds[0] for p in pieces)], axis=0)
    hi = np.max([mesh.bounds[1], *(p.bounds[1] for p in pieces)], axis=0)
    pts = np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))
    grid = _PointGrid(pts, lo, hi)
    in_mesh = mesh.contains(pts)
    per_point = float(np.prod(hi - lo)) / n / (0.5 * float(mesh.area))

    def hull(vertices: np.ndarray, among: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """(vertices of the hull (V, 3), indices of the points inside it, of those not yet
        covered when ``among`` (N,) bool is given)."""
        h = ConvexHull(vertices)
        cand = grid.query(vertices.min(axis=0), vertices.max(axis=0))
        if among is not None:
            cand = cand[among[cand]]
        # faces a few at a time: most points of the box leave at the first ones
        for start in range(0, len(h.equations), 8):
            eq = h.equations[start:start + 8]
            cand = cand[np.all(pts[cand] @ eq[:, :3].T + eq[:, 3] <= 1e-9, axis=1)]
        return vertices[h.vertices], cand

    # covered only grows: a merged hull holds both pieces, so what they covered stays covered
    covered = np.zeros(n, dtype=bool)
    verts: dict[int, np.ndarray] = {}
    for i, p in enumerate(pieces):
        verts[i], inside = hull(np.asarray(p.vertices, dtype=np.float64))
        covered[inside] = True
    centres = {i: v.mean(axis=0) for i, v in verts.items()}
    err = float(np.sum(covered & ~in_mesh) + np.sum(in_mesh & ~covered)) * per_point
    heap: list = []
    tick = itertools.count()

    def added(new: np.ndarray) -> float:
        """Change of the shape error (m) when the points ``new`` become covered."""
        return float(np.sum(~in_mesh[new]) - np.sum(in_mesh[new])) * per_point

    def pair_up(a: int) -> None:
        others = np.array([i for i in verts if i != a])
        if not len(others):
            return
        dist = np.linalg.norm(np.array([centres[i] for i in others]) - centres[a], axis=1)
        for b in others[np.argsort(dist, kind="stable")[:neighbours]].tolist():
            v, new = hull(np.vstack([verts[a], verts[b]]), among=~covered)
            heapq.heappush(heap, (added(new), min(a, b), max(a, b), next(tick), v, new))

    for i in list(verts):
        pair_up(i)
    label = len(pieces)
    while heap and len(verts) > 1:
        c, a, b, _, v, new = heapq.heappop(heap)
        if a not in verts or b not in verts:
            continue
        new = new[~covered[new]]         # other merges may have covered some of its points
        fresh = added(new)
        if fresh > c + 1e-12:
            heapq.heappush(heap, (fresh, a, b, next(tick), v, new))
            continue
        if len(verts) <= max_pieces and (fresh > free or err + fresh > max_error):
            break
        del verts[a], verts[b], centres[a], centres[b]
        verts[label], centres[label] = v, v.mean(axis=0)
        covered[new] = True
        err += fresh
        pair_up(label)
        label += 1
    if len(verts) == len(pieces):
        return pieces
    return [trimesh.convex.convex_hull(v) for v in verts.values()]


def surface_pieces(mesh: trimesh.Trimesh, size: float) -> list[trimesh.Trimesh]:
    """Convex pieces of the closed ``mesh`` (metres, its frame) built from its surface.

    The faces (subdivided to edges <= ``size`` / 2) are split into ~area / size² spatial
    clusters (seeded k-means on their centroids; 8 to :data:`MAX_SURFACE_PIECES`); a piece is
    the convex hull of one cluster's vertices and of each vertex's point halfway to the opposite
    wall (a ray along the inward vertex normal to its first exit; a point that falls outside
    the mesh is dropped). Every face lies in a piece and the pieces of the two sides of a wall or
    solid meet in the middle, so they hold the whole material; what a piece adds outside the
    mesh is its cluster's curvature (a few mm at ``size`` = 3 cm) and what it spans across a
    concave gap narrower than ``size``."""
    from scipy.cluster.vq import kmeans2

    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=size / 2,
                                            max_iter=12)
    normals = trimesh.Trimesh(v, f, process=False).vertex_normals
    start = v - normals * 1e-5
    hits, ray, _ = mesh.ray.intersects_location(start, -normals, multiple_hits=False)
    depth = np.zeros(len(v))
    depth[ray] = np.linalg.norm(hits - start[ray], axis=1)
    mid = v - normals * (0.5 * depth)[:, None]
    inner = (depth > 0) & mesh.contains(mid)
    k = int(np.clip(np.ceil(float(mesh.area) / size**2), 8, MAX_SURFACE_PIECES))
    _, label = kmeans2(v[f].mean(axis=1), k, minit="++", seed=0, iter=20)
    pieces = []
    for c in np.unique(label):
        ids = np.unique(f[label == c])
        try:
            hull = trimesh.convex.convex_hull(np.vstack([v[ids], mid[ids[inner[ids]]]]))
        except Exception:  # noqa: BLE001 - flat cluster: qhull refuses it
            continue
        if hull.volume > 0:
            pieces.append(hull)
    return pieces


def _write_pieces(pieces: list[trimesh.Trimesh], path: Path) -> None:
    lines, offset = [], 1
    for i, piece in enumerate(pieces):
        lines.append(f"o piece_{i}")
        lines.extend(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in piece.vertices)
        lines.extend(f"f {a + offset} {b + offset} {c + offset}" for a, b, c in piece.faces)
        offset += len(piece.vertices)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)


def run_vhacd(mesh: trimesh.Trimesh, **params) -> list[trimesh.Trimesh]:
    """Convex pieces of ``mesh`` (metres, its own frame) from V-HACD 4 (``vhacdx``).

    ``params`` override :data:`VHACD_PARAMS`. Falls back to the convex hull when V-HACD returns
    nothing usable (e.g. a badly open mesh).
    """
    import vhacdx

    # V-HACD 4 voxelises large triangles badly (a 12-triangle box comes back as slivers of 3 %
    # of its volume): subdivide to edges of <= 1/20 of the object's size first.
    vertices, faces = trimesh.remesh.subdivide_to_size(
        mesh.vertices, mesh.faces, max_edge=float(mesh.extents.max()) / 20.0, max_iter=12
    )
    parts = vhacdx.compute_vhacd(
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(faces, dtype=np.uint32),
        **{**VHACD_PARAMS, **params},
    )
    pieces = []
    for vertices, faces in parts:
        if len(vertices) < 4:
            continue
        try:
            hull = trimesh.Trimesh(vertices, faces.reshape(-1, 3)).convex_hull
        except Exception:  # noqa: BLE001 - flat sliver: qhull refuses it
            continue
        if hull.volume > 0:
            pieces.append(hull)
    if not pieces:
        pieces = [mesh.convex_hull]
    return pieces


def decomposition_path(asset: ObjectAsset) -> Path:
    """Path of ``asset``'s cached convex decomposition OBJ (computed on first call)."""
    folder = cache_dir() / "vhacd"
    folder.mkdir(parents=True, exist_ok=True)
    exact = asset.pieces_factory is not None
    path = folder / f"{asset.mesh_hash}-{'source' if exact else PARAMS_KEY}.obj"
    if path.is_file():
        return path
    if exact:  # the object is a union of convex pieces: they are its exact decomposition
        _write_pieces(asset.pieces_factory(), path)
        return path
    mesh = asset.mesh
    hull = mesh.convex_hull
    ratio = float(mesh.volume / hull.volume) if mesh.is_volume and hull.volume > 0 else 0.0
    if ratio > CONVEX_RATIO:
        pieces = [hull]
    else:
        pieces = tight_pieces(mesh, asset.name)
    _write_pieces(pieces, path)
    log.debug("decomposed %s into %d pieces -> %s", asset.name, len(pieces), path)
    return path


def tight_pieces(mesh: trimesh.Trimesh, name: str = "") -> list[trimesh.Trimesh]:
    """The decomposition of a concave ``mesh``: for a closed mesh, the first of the
    :func:`surface_pieces` (:data:`SURFACE_SIZES` in turn) and V-HACD within
    :data:`MAX_SHAPE_ERROR`, else the one with the least :func:`shape_error`, then
    :func:`merge_pieces` down to at most :data:`MAX_PIECES`; V-HACD for an open mesh."""
    if not mesh.is_volume:
        return run_vhacd(mesh)
    best, best_err = None, float("inf")
    makers = [lambda s=s: surface_pieces(mesh, s) for s in SURFACE_SIZES] + [
        lambda: run_vhacd(mesh)]
    for make in makers:
        pieces = make()
        if not pieces:
            continue
        err = sum(shape_error(mesh, pieces))
        if err < best_err:
            best, best_err = pieces, err
        if best_err <= MAX_SHAPE_ERROR:
            break
    if best is None:
        return [mesh.convex_hull]
    merged = merge_pieces(mesh, best)
    log.debug("%s: %d pieces (merged from %d), shape error %.1f mm before merging", name,
              len(merged), len(best), best_err * 1e3)
    return merged


def convex_pieces(asset: ObjectAsset) -> list[trimesh.Trimesh]:
    """The convex pieces (object frame, metres) stored in ``decomposition_path(asset)``."""
    mesh = trimesh.load(decomposition_path(asset), force="mesh", process=False)
    parts = mesh.split(only_watertight=False)
    return [trimesh.Trimesh(np.asarray(pp.vertices), np.asarray(pp.faces)).convex_hull
            for pp in parts]
