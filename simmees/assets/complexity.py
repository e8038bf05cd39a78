"""A mesh-complexity measure that decides an object's difficulty level (1 / 2 / 3).

The score is a weighted sum of five dimensionless terms, each in [0, 1]::

    score = W_CONCAVITY * concavity   # 1 - volume / convex-hull volume
          + W_PARTS     * parts       # min(significant components - 1, 3) / 3
          + W_GENUS     * genus       # min(genus (through-holes, handles), 3) / 3
          + W_CREASE    * crease      # min(length of sharp concave edges / sqrt(area) / 6, 1)
          + W_ROUGHNESS * roughness   # min(ROUGH_BAND * length of short bent edges / area, 1)

* concavity: 0 for a convex solid, -> 1 for thin, hollow or very non-convex shapes.  For meshes
  that are not volumes the volume of the union of their pieces' convex hulls (Monte Carlo)
  replaces ``volume``.  Smooth cavities
  (bowls) score here only, so containers are level 2, not 3.
* parts: connected components holding >= 2 % of the total volume (disjoint pieces).
* genus: from the Euler characteristic, ``sum(2 - chi_i) / 2`` over watertight components.
* crease: sharp (> 35 degrees) *concave* edges -- grooves, slots, holes, steps, junctions of
  protrusions -- scale-free (divided by the square root of the surface area).  Convex solids
  have none.
* roughness: short (< 6 mm) edges bent between 20 and 70 degrees, as the area of a 3 mm band
  around them over the surface area: fine relief a suction lip cannot seal on.  Smoothly
  tessellated primitives (angles < 6 degrees) and feature edges (box rims, > 70 degrees) add
  nothing.

``level_from_score``: level 1 if ``score < LEVEL2_MIN``, level 3 if ``score >= LEVEL3_MIN``,
else level 2.  Thresholds were tuned on the built-in library (see docs/objects.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

__all__ = [
    "Complexity",
    "mesh_complexity",
    "level_from_score",
    "LEVEL2_MIN",
    "LEVEL3_MIN",
    "MEASURE_VERSION",
]

W_CONCAVITY = 0.3
W_PARTS = 0.3
W_GENUS = 0.9
W_CREASE = 1.0
W_ROUGHNESS = 0.8
CREASE_NORM = 6.0
ROUGH_EDGE_LEN = 0.006  # metres
ROUGH_BAND = 0.003  # metres
CREASE_ANGLE_DEG = 35.0
ROUGH_ANGLE_DEG = 20.0
ROUGH_ANGLE_MAX_DEG = 70.0  # sharper edges are features (box rims), not roughness
PART_MIN_SHARE = 0.02
LEVEL2_MIN = 0.06
LEVEL3_MIN = 0.45
#: bump when the measure changes (part of the library metadata cache key)
MEASURE_VERSION = 1


@dataclass(frozen=True)
class Complexity:
    """The measure's terms (each in [0, 1] except ``n_parts``/``genus_count``) and ``score``."""

    concavity: float
    n_parts: int
    genus_count: int
    crease: float
    roughness: float
    score: float

    def as_dict(self) -> dict:
        return asdict(self)


def _hull_volume(mesh: trimesh.Trimesh) -> float:
    try:
        return float(mesh.convex_hull.volume)
    except Exception:  # noqa: BLE001 - flat or degenerate piece (qhull refuses): no volume
        return 0.0


def _filled_volume(mesh: trimesh.Trimesh, n: int = 20000) -> float:
    """Volume (m^3) of the union of the convex hulls of ``mesh``'s connected pieces, by Monte Carlo
    with a fixed seed (exact in the limit for meshes made of convex pieces, an over-estimate for
    open or broken ones)."""
    planes = []
    for piece in mesh.split(only_watertight=False):
        try:
            hull = piece.convex_hull
        except Exception:  # noqa: BLE001 - flat piece: no volume
            continue
        planes.append((hull.face_normals, np.einsum("ij,ij->i", hull.face_normals,
                                                    hull.triangles[:, 0])))
    if not planes:
        return 0.0
    lo, hi = mesh.bounds
    pts = np.random.default_rng(0).uniform(lo, hi, size=(n, 3))
    inside = np.zeros(n, dtype=bool)
    for normals, offsets in planes:
        inside |= np.all(pts @ normals.T <= offsets + 1e-12, axis=1)
    return float(inside.mean() * np.prod(hi - lo))


def _parts_and_genus(mesh: trimesh.Trimesh) -> tuple[int, int]:
    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        parts = [mesh]
    vols = np.array([abs(p.volume) if p.is_watertight else _hull_volume(p) for p in parts])
    total = max(float(vols.sum()), 1e-12)
    n_parts = int(np.sum(vols >= PART_MIN_SHARE * total))
    genus = 0
    for p, v in zip(parts, vols, strict=True):
        if p.is_watertight and v >= PART_MIN_SHARE * total:
            genus += max(0, int(round((2 - p.euler_number) / 2)))
    return max(n_parts, 1), genus


def _crease_and_roughness(mesh: trimesh.Trimesh) -> tuple[float, float]:
    if len(mesh.faces) < 4 or len(mesh.face_adjacency) == 0:
        return 0.0, 0.0
    angles = mesh.face_adjacency_angles
    edges = mesh.face_adjacency_edges
    lengths = np.linalg.norm(mesh.vertices[edges[:, 0]] - mesh.vertices[edges[:, 1]], axis=1)
    area = max(float(mesh.area), 1e-12)
    sharp_concave = (angles > np.radians(CREASE_ANGLE_DEG)) & ~mesh.face_adjacency_convex
    crease = float(lengths[sharp_concave].sum()) / np.sqrt(area) / CREASE_NORM
    bent = (angles > np.radians(ROUGH_ANGLE_DEG)) & (angles < np.radians(ROUGH_ANGLE_MAX_DEG))
    bent &= lengths < ROUGH_EDGE_LEN
    rough = ROUGH_BAND * float(lengths[bent].sum()) / area
    return float(min(crease, 1.0)), float(min(rough, 1.0))


def mesh_complexity(mesh: trimesh.Trimesh) -> Complexity:
    """The complexity terms and score of ``mesh`` (metres; any frame)."""
    hull_volume = float(mesh.convex_hull.volume)
    volume = abs(float(mesh.volume)) if mesh.is_volume else _filled_volume(mesh)
    concavity = float(np.clip(1.0 - volume / max(hull_volume, 1e-12), 0.0, 1.0))
    n_parts, genus = _parts_and_genus(mesh)
    crease, rough = _crease_and_roughness(mesh)
    score = (
        W_CONCAVITY * concavity
        + W_PARTS * min(n_parts - 1, 3) / 3.0
        + W_GENUS * min(genus, 3) / 3.0
        + W_CREASE * crease
        + W_ROUGHNESS * rough
    )
    return Complexity(
        round(concavity, 5), n_parts, genus, round(crease, 5), round(rough, 5), round(score, 5)
    )


def level_from_score(score: float) -> int:
    """Difficulty level (1, 2 or 3) of a complexity score."""
    if score < LEVEL2_MIN:
        return 1
    if score >= LEVEL3_MIN:
        return 3
    return 2
