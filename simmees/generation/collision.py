"""Exact gripper / suction-cup collision against the static twin, and the closing-region check.

Each end-effector link is a set of convex pieces (``EndEffector.convex_parts``) eroded by the
collision ``tolerance`` (contacts shallower than it are not collisions). A pose collides when a
piece (1) dips below the ground plane z = 0 (analytic, vectorised), (2) overlaps an object's
triangles (fcl convex-vs-BVH against the scene's persistent manager, one ``setTransform`` per
piece and pose — no tree is rebuilt), or (3) lies wholly inside an object (ray parity of the
piece centroids). All poses are T_world_grasp (design.md §2), metres.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection

from simmees.assets import gripper_meshes as gm
from simmees.assets.end_effectors import EndEffector, get_end_effector
from simmees.config import Config
from simmees.generation.candidates import (
    GraspCandidates,
    SuctionCandidates,
    SurfacePoints,
    grasp_candidates,
    sample_surface_points,
    suction_candidates,
    suction_poses,
)
from simmees.generation.geometry import SceneGeometry
from simmees.generation.seal import DexNetSeal, SpiderWebSeal

log = logging.getLogger(__name__)

__all__ = [
    "ConvexSet",
    "gripper_convex_set",
    "suction_approach_set",
    "collision_free",
    "check_gripper_collision",
    "check_closing_region",
    "closing_region_counts",
    "check_suction_approach",
    "AnalyticResult",
    "analyze_scene",
]


def erode(vertices: np.ndarray, amount: float) -> np.ndarray:
    """Vertices of the convex hull of ``vertices`` shrunk by moving every face ``amount`` in."""
    if amount <= 0:
        return np.asarray(vertices, dtype=np.float64)
    h = ConvexHull(vertices)
    eq = h.equations.copy()
    eq[:, 3] += amount
    centre = np.mean(vertices[h.vertices], axis=0)
    if np.any(eq[:, :3] @ centre + eq[:, 3] >= -1e-9):  # thinner than 2 × amount: keep as is
        return np.asarray(vertices, dtype=np.float64)
    return HalfspaceIntersection(eq, centre).intersections


class ConvexSet:
    """Eroded convex pieces of an end effector's links, ready for repeated fcl queries.

    ``pieces[link]`` are fcl ``CollisionObject`` s in the link's canonical frame; a pose moves
    link ``l`` by T_world_grasp @ Trans(offset_l) (see ``EndEffector.link_offsets``).
    """

    def __init__(self, parts: dict[str, list[Any]], tolerance: float) -> None:
        import fcl

        self.links = list(parts)
        self.objects: dict[str, list[Any]] = {}
        self.vertices: dict[str, np.ndarray] = {}
        self.centroids: dict[str, np.ndarray] = {}
        for link, meshes in parts.items():
            objs, verts, cents = [], [], []
            for m in meshes:
                v = erode(np.asarray(m.vertices, dtype=np.float64), tolerance)
                hm = gm.hull(v)
                faces = np.hstack([np.full((len(hm.faces), 1), 3), hm.faces]).ravel()
                geom = fcl.Convex(np.asarray(hm.vertices), len(hm.faces), faces)
                objs.append(fcl.CollisionObject(geom, fcl.Transform()))
                verts.append(hm.vertices)
                cents.append(hm.vertices.mean(axis=0))
            self.objects[link] = objs
            self.vertices[link] = np.concatenate(verts)
            self.centroids[link] = np.array(cents)


_SETS: dict[tuple, ConvexSet] = {}


def gripper_convex_set(ee: EndEffector, primitive: bool = False, tolerance: float = 5e-4):
    """Cached :class:`ConvexSet` of ``ee`` (canonical links, width 0, depth 0)."""
    key = (id(ee), ee.name, "grip", primitive, tolerance)
    if key not in _SETS:
        _SETS[key] = ConvexSet(ee.canonical_parts(primitive), tolerance)
    return _SETS[key]


def suction_approach_set(
    ee: EndEffector, clearance: float, margin: float = 0.002, primitive: bool = False,
    tolerance: float = 5e-4,
) -> ConvexSet:
    """Cup + shaft swept from ``margin`` to ``margin + clearance`` back along −x (cached).

    Each convex piece's sweep along a line is the hull of the piece and its translate, so the
    set covers the whole approach path from pre-contact to just above the contact plane.
    """
    key = (id(ee), ee.name, "suction", clearance, margin, primitive, tolerance)
    if key not in _SETS:
        swept = []
        for m in ee.canonical_parts(primitive)["body"]:
            v = np.asarray(m.vertices) - [margin, 0.0, 0.0]
            swept.append(gm.hull(np.concatenate([v, v - [clearance, 0.0, 0.0]])))
        _SETS[key] = ConvexSet({"body": swept}, tolerance)
    return _SETS[key]


def _link_transforms(poses: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(N, 3, 4) [R | t] of a link with per-pose canonical offsets (N, 3)."""
    R = poses[:, :3, :3]
    t = poses[:, :3, 3] + np.einsum("nij,nj->ni", R, offsets)
    return np.concatenate([R, t[:, :, None]], axis=2)


def collision_free(
    geometry: SceneGeometry, cset: ConvexSet, link_tf: dict[str, np.ndarray]
) -> np.ndarray:
    """(N,) bool: no link piece hits the ground, an object, or sits inside an object.

    ``link_tf[link]`` is (N, 3, 4) per-pose [R | t] of that link's canonical frame.
    """
    import fcl

    n = len(next(iter(link_tf.values())))
    free = np.ones(n, dtype=bool)
    if geometry.ground:
        for link, tf in link_tf.items():
            z = np.einsum("nj,vj->nv", tf[:, 2, :3], cset.vertices[link]) + tf[:, 2, 3:4]
            free &= z.min(axis=1) >= 0.0
    if geometry.num_instances == 0:
        return free
    manager = geometry.collision_manager
    request = fcl.CollisionRequest()
    callback = fcl.defaultCollisionCallback
    order = sorted(cset.objects, key=lambda link: link == "palm")  # fingers hit most often
    for i in np.flatnonzero(free):
        hit = False
        for link in order:
            objs = cset.objects[link]
            tf = link_tf[link][i]
            ftf = fcl.Transform(tf[:, :3], tf[:, 3])
            for obj in objs:
                obj.setTransform(ftf)
                data = fcl.CollisionData(request=request)
                manager.collide(obj, data, callback)
                if data.result.is_collision:
                    hit = True
                    break
            if hit:
                break
        free[i] = not hit
    idx = np.flatnonzero(free)
    if len(idx):
        cents = [
            np.einsum("nij,cj->nci", link_tf[l][idx, :, :3], cset.centroids[l])
            + link_tf[l][idx, None, :, 3]
            for l in cset.links
        ]
        c = np.concatenate(cents, axis=1)
        inside = geometry.contains(c.reshape(-1, 3)).reshape(len(idx), -1).any(axis=1)
        free[idx[inside]] = False
    return free


def _widths_depths(ee: EndEffector, n: int, widths, depths) -> tuple[np.ndarray, np.ndarray]:
    w = np.full(n, ee.spec.max_width) if widths is None else np.broadcast_to(widths, (n,))
    d = np.zeros(n) if depths is None else np.broadcast_to(depths, (n,))
    if np.any(w < 0) or np.any(w > ee.spec.max_width + 1e-9):
        raise ValueError(f"{ee.name}: widths must lie in [0, {ee.spec.max_width}]")
    return np.asarray(w, dtype=np.float64), np.asarray(d, dtype=np.float64)


def check_gripper_collision(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    poses: np.ndarray,
    widths: np.ndarray | float | None = None,
    depths: np.ndarray | float | None = None,
    primitive: bool = False,
    target_ids: np.ndarray | None = None,
    tolerance: float = 5e-4,
    min_points: int = 10,
) -> np.ndarray:
    """(N,) bool collision-free for parallel-jaw poses (N, 4, 4) T_world_grasp.

    ``widths`` (N,) jaw openings (default: max), ``depths`` (N,) grasp depths (fingertips at
    x = depth; default 0). ``primitive`` uses the simplified (GraspNet-style) model. With
    ``target_ids`` (N,) the result also requires ≥ ``min_points`` target surface samples inside
    the closing region (:func:`check_closing_region`).
    """
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    if end_effector.is_suction:
        raise ValueError(f"{end_effector.name} is a suction cup; use check_suction_approach")
    w, d = _widths_depths(end_effector, len(P), widths, depths)
    cset = gripper_convex_set(end_effector, primitive, tolerance)
    zero = np.zeros(len(P))
    offs = {
        "palm": np.stack([d, zero, zero], 1),
        "left_finger": np.stack([d, w / 2, zero], 1),
        "right_finger": np.stack([d, -w / 2, zero], 1),
    }
    free = collision_free(geometry, cset, {k: _link_transforms(P, v) for k, v in offs.items()})
    if target_ids is not None:
        free &= check_closing_region(geometry, end_effector, P, target_ids, w, d, min_points)
    return free


def closing_region_counts(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    poses: np.ndarray,
    target_ids: np.ndarray,
    widths: np.ndarray | float | None = None,
    depths: np.ndarray | float | None = None,
) -> np.ndarray:
    """(N,) int64 number of the target's surface samples inside each pose's closing region."""
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    tid = np.broadcast_to(np.asarray(target_ids), (len(P),))
    w, d = _widths_depths(end_effector, len(P), widths, depths)
    s = end_effector.spec
    counts = np.zeros(len(P), dtype=np.int64)
    half = np.stack([np.full(len(P), s.pad_length / 2), w / 2, np.full(len(P), s.pad_height / 2)],
                    axis=1)
    centre_local = np.stack([d - s.pad_length / 2, np.zeros(len(P)), np.zeros(len(P))], axis=1)
    centre = P[:, :3, 3] + np.einsum("nij,nj->ni", P[:, :3, :3], centre_local)
    for inst in np.unique(tid):
        if inst < 1 or inst > geometry.num_instances:
            continue
        rows = np.flatnonzero(tid == inst)
        pts = geometry.surface_points(int(inst))
        balls = geometry.surface_tree(int(inst)).query_ball_point(
            centre[rows], r=np.linalg.norm(half[rows], axis=1) + 1e-9
        )
        lens = np.fromiter((len(b) for b in balls), dtype=np.int64, count=len(rows))
        if lens.sum() == 0:
            continue
        flat = np.concatenate([np.asarray(b, dtype=np.int64) for b in balls])
        owner = np.repeat(np.arange(len(rows)), lens)
        r = rows[owner]
        local = np.einsum("nji,nj->ni", P[r, :3, :3], pts[flat] - centre[r])
        inside = np.all(np.abs(local) <= half[r], axis=1)
        counts[rows] = np.bincount(owner[inside], minlength=len(rows))
    return counts


def check_closing_region(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    poses: np.ndarray,
    target_ids: np.ndarray,
    widths: np.ndarray | float | None = None,
    depths: np.ndarray | float | None = None,
    min_points: int = 10,
) -> np.ndarray:
    """(N,) bool: the target occupies the closing region (≥ ``min_points`` surface samples).

    The closing region is ``EndEffector.closing_region(width, depth)``; the samples are the
    twin's :meth:`SceneGeometry.surface_points` (~``sample_spacing`` apart).
    """
    counts = closing_region_counts(geometry, end_effector, poses, target_ids, widths, depths)
    return counts >= int(min_points)


def check_suction_approach(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    points: np.ndarray,
    normals: np.ndarray,
    clearance: float = 0.10,
    margin: float = 0.002,
    primitive: bool = False,
    tolerance: float = 5e-4,
) -> np.ndarray:
    """(N,) bool: cup + shaft stay collision-free from ``clearance`` back to the contact.

    The cup's lip is checked from ``margin`` (m) above the contact plane (the contact itself
    is the seal model's business) back to ``margin + clearance`` along the outward normal.
    """
    if not end_effector.is_suction:
        raise ValueError(f"{end_effector.name} is a parallel jaw; use check_gripper_collision")
    P = suction_poses(points, normals)
    cset = suction_approach_set(end_effector, clearance, margin, primitive, tolerance)
    return collision_free(geometry, cset, {"body": P[:, :3, :]})


# --- one call per scene ---------------------------------------------------------------------
@dataclass
class AnalyticResult:
    """Candidates of one end effector and their per-stage verdicts.

    ``stages[name]`` is (M,) int8: 1 pass, 0 fail, −1 not evaluated. Parallel jaws:
    ``collision`` (detailed mesh), ``closing_region`` (≥ min points between the fingers),
    ``collision_primitive`` (simplified gripper; ablations only). Suction: ``approach`` (cup + shaft
    along the approach path), ``seal`` (spider web), ``seal_dexnet`` (ablations only).
    ``seal_reason`` (suction only) is the (M,) int8 :class:`SealFailure` code of ``seal``.
    ``passed`` is the conjunction of the method's own stages (not the ablations).
    """

    candidates: GraspCandidates | SuctionCandidates
    stages: dict[str, np.ndarray]
    seal_reason: np.ndarray | None = None

    @property
    def passed(self) -> np.ndarray:
        keys = ("approach", "seal") if self.seal_reason is not None else (
            "collision", "closing_region")
        return np.logical_and.reduce([self.stages[k] == 1 for k in keys])


def _i8(ok: np.ndarray) -> np.ndarray:
    return np.asarray(ok, dtype=np.int8)


def analyze_scene(
    geometry: SceneGeometry,
    points: np.ndarray,
    normals: np.ndarray,
    instance_ids: np.ndarray,
    end_effectors: Sequence[str | EndEffector] | None,
    config: Config,
    rng: np.random.Generator,
) -> dict[str, AnalyticResult]:
    """Candidates + analytic verdicts for every end effector, from a world-frame object cloud.

    ``points``/``normals`` (N, 3) and ``instance_ids`` (N,) as in :mod:`candidates`;
    ``end_effectors`` names or models (None: ``config.end_effectors``). Farthest-point samples
    are drawn once per kind (parallel jaw / suction) and shared by the grippers of that kind.
    """
    ees = [get_end_effector(e) if isinstance(e, str) else e
           for e in (config.end_effectors if end_effectors is None else end_effectors)]
    cc, col, sc = config.candidates, config.collision, config.seal
    surf: dict[bool, SurfacePoints] = {}
    out: dict[str, AnalyticResult] = {}
    for ee in ees:
        if ee.is_suction not in surf:
            per = cc.suction_points_per_object if ee.is_suction else cc.grasp_points_per_object
            surf[ee.is_suction] = sample_surface_points(
                points, normals, instance_ids, per, cc.darboux_radius, rng)
        s = surf[ee.is_suction]
        if ee.is_suction:
            cand = suction_candidates(s, ee)
            appr = check_suction_approach(geometry, ee, cand.points, cand.normals,
                                          sc.approach_clearance, tolerance=col.tolerance)
            diag = SpiderWebSeal.from_config(ee, sc).diagnose(
                geometry, cand.points, cand.normals, cand.instance_ids)
            stages = {"approach": _i8(appr), "seal": _i8(diag.ok),
                      "seal_dexnet": np.full(len(cand), -1, np.int8)}
            if config.ablations:
                stages["seal_dexnet"] = _i8(DexNetSeal.from_config(ee, sc).evaluate(
                    geometry, cand.points, cand.normals, cand.instance_ids))
            out[ee.name] = AnalyticResult(cand, stages, diag.reason)
        else:
            cand = grasp_candidates(s, ee, cc.grasp_rotations, cc.grasp_standoffs, rng)
            args = (geometry, ee, cand.poses, cand.widths, cand.depths)
            stages = {
                "collision": _i8(check_gripper_collision(*args, tolerance=col.tolerance)),
                "closing_region": _i8(check_closing_region(
                    geometry, ee, cand.poses, cand.instance_ids, cand.widths, cand.depths,
                    col.min_points_between_fingers)),
                "collision_primitive": np.full(len(cand), -1, np.int8),
            }
            if config.ablations:
                stages["collision_primitive"] = _i8(check_gripper_collision(
                    *args, primitive=True, tolerance=col.tolerance))
            out[ee.name] = AnalyticResult(cand, stages)
        log.debug("%s: %d candidates, %d pass", ee.name, len(cand), out[ee.name].passed.sum())
    return out
