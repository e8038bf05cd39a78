"""Exact gripper / suction-cup collision against the static twin, and the closing-region check.

Each end-effector link is a set of convex pieces (``EndEffector.convex_parts``) eroded by the
collision ``tolerance`` (contacts shallower than it are not collisions). A pose collides when a
piece (1) dips below the ground plane z = 0 (analytic, vectorised), (2) overlaps an object's
triangles (fcl convex-vs-BVH against the scene's persistent manager, one ``setTransform`` per
piece and pose — no tree is rebuilt), or (3) lies wholly inside an object (ray parity of the
piece centroids). All poses are T_world_grasp (docs/conventions.md), metres.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection

from simmees.assets import gripper_meshes as gm
from simmees.assets.end_effectors import EndEffector
from simmees.config import SealConfig
from simmees.generation.analytic.candidates import suction_poses
from simmees.generation.analytic.geometry import SceneGeometry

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
    "check_suction_approach_rays",
    "check_cup_approach",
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


#: at most this many (candidate, surface sample) pairs are tested at once by
#: :func:`closing_region_counts`
_PAIR_BUDGET = 1_000_000


def _dot(rel: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Row-wise ``rel · axis`` as three multiply-adds in a fixed order (elementwise, never
    BLAS), so a sample's coordinate is the same bits however the candidates are grouped."""
    return rel[..., 0] * axis[..., 0] + rel[..., 1] * axis[..., 1] + rel[..., 2] * axis[..., 2]


def closing_region_counts(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    poses: np.ndarray,
    target_ids: np.ndarray,
    widths: np.ndarray | float | None = None,
    depths: np.ndarray | float | None = None,
    cube: float | None = None,
) -> np.ndarray:
    """(N,) int64 number of the target's surface samples inside each pose's closing region.

    The closing region of pose i (origin o, axes x, y, z) is the box |(p−o)·x − c_i| ≤
    pad_length/2, |(p−o)·y| ≤ w_i/2, |(p−o)·z| ≤ pad_height/2, with c_i = d_i − pad_length/2;
    with ``cube`` (an edge, m) it is the cube of that edge centred on the closing axis at
    c_i = d_i − finger_depth/2 (the authors' middle box, :func:`check_closing_region`).
    Candidates that share an origin and a target (the rotations and standoffs of one surface
    point) share one ball query of the target's sample tree, whose radius covers all their
    boxes; the thin z slab of each distinct z axis is cut first, and only the samples in it
    are tested against the boxes of the candidates with that axis. Every coordinate is an
    elementwise product sum, so a count depends only on its own pose (any split of the poses
    gives the same counts); memory is bounded by ``_PAIR_BUDGET`` pairs at a time, whatever N.
    """
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    n = len(P)
    tid = np.broadcast_to(np.asarray(target_ids), (n,)).astype(np.int64)
    w, d = _widths_depths(end_effector, n, widths, depths)
    s = end_effector.spec
    counts = np.zeros(n, dtype=np.int64)
    rows = np.flatnonzero((tid >= 1) & (tid <= geometry.num_instances))
    if not len(rows):
        return counts
    if cube is None:
        hx, hz = s.pad_length / 2, s.pad_height / 2
        hy = w / 2
        cx = d - s.pad_length / 2  # box centre along the grasp x axis
    else:
        hx = hz = float(cube) / 2
        hy = np.full(n, hx)
        cx = d - s.finger_depth / 2
    reach = np.abs(cx) + np.sqrt(hx**2 + hy**2 + hz**2) + 1e-9  # origin -> farthest corner
    origin = P[:, :3, 3]
    key = np.column_stack([origin[rows], tid[rows].astype(np.float64)])
    _, group = np.unique(key, axis=0, return_inverse=True)
    group = group.reshape(-1)
    order = np.argsort(group, kind="stable")
    bounds = np.flatnonzero(np.diff(group[order])) + 1
    for members in np.split(rows[order], bounds):
        inst = int(tid[members[0]])
        o = origin[members[0]]
        near = geometry.surface_tree(inst).query_ball_point(o, r=float(reach[members].max()))
        if not near:
            continue
        rel = geometry.surface_points(inst)[np.asarray(near, dtype=np.int64)] - o  # (Q, 3)
        rots, inv = np.unique(P[members, :3, :3].reshape(-1, 9), axis=0, return_inverse=True)
        rots = rots.reshape(-1, 3, 3)
        inv = inv.reshape(-1)
        # the thin z slab of each distinct orientation first: (U, Q)
        in_slab = np.abs(_dot(rel[None, :, :], rots[:, None, :, 2])) <= hz
        for u in range(len(rots)):
            rs = rel[in_slab[u]]
            if not len(rs):
                continue
            lx, ly = _dot(rs, rots[u, :, 0]), np.abs(_dot(rs, rots[u, :, 1]))
            mu = members[inv == u]
            block = max(1, _PAIR_BUDGET // len(rs))
            for b in range(0, len(mu), block):
                mb = mu[b:b + block]
                inside = (np.abs(lx[None, :] - cx[mb, None]) <= hx) \
                    & (ly[None, :] <= hy[mb, None])
                counts[mb] = inside.sum(axis=1)
    return counts


def check_closing_region(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    poses: np.ndarray,
    target_ids: np.ndarray,
    widths: np.ndarray | float | None = None,
    depths: np.ndarray | float | None = None,
    min_points: int = 10,
    mode: str = "pads",
    cube_size: float = 0.01,
) -> np.ndarray:
    """(N,) bool: something is between the fingers.

    ``mode="pads"``: the target occupies the closing region (≥ ``min_points`` surface
    samples), the box ``EndEffector.closing_region(width, depth)`` the pads sweep; the samples
    are the twin's :meth:`SceneGeometry.surface_points` (~``sample_spacing`` apart).
    ``mode="mid_cube"``: the authors' released code (its "box_middle": a 1 cm cube in the
    middle of the Fetch's fingers that a PhysX overlap query must find occupied): a cube of
    edge ``cube_size`` on the closing axis, half the finger depth behind the fingertips, meets
    an object — a target surface sample inside it, or its centre inside an object (a cube deep
    inside a thick target holds no surface sample).
    """
    if mode == "pads":
        counts = closing_region_counts(geometry, end_effector, poses, target_ids, widths, depths)
        return counts >= int(min_points)
    if mode != "mid_cube":
        raise ValueError(f"unknown closing check {mode!r}; valid: pads, mid_cube")
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    counts = closing_region_counts(geometry, end_effector, P, target_ids, widths, depths,
                                   cube=cube_size)
    ok = counts >= 1
    if not ok.all():
        _, d = _widths_depths(end_effector, len(P), widths, depths)
        rest = np.flatnonzero(~ok)
        behind = d[rest] - end_effector.spec.finger_depth / 2
        ok[rest] = geometry.contains(P[rest, :3, 3] + P[rest, :3, 0] * behind[:, None])
    return ok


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
    P = _cup_poses(end_effector, points, normals)
    cset = suction_approach_set(end_effector, clearance, margin, primitive, tolerance)
    return collision_free(geometry, cset, {"body": P[:, :3, :]})


def _cup_poses(end_effector: EndEffector, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """:func:`suction_poses` of a suction cup's candidates (x = −n, y / z the lip plane's
    tangents); a parallel jaw is refused."""
    if not end_effector.is_suction:
        raise ValueError(f"{end_effector.name} is a parallel jaw; use check_gripper_collision")
    return suction_poses(points, normals)


def check_suction_approach_rays(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    points: np.ndarray,
    normals: np.ndarray,
    clearance: float = 0.10,
    margin: float = 0.002,
    rays: int = 64,
) -> np.ndarray:
    """(N,) bool: the authors' approach check (``reference.md``): ``rays`` rays along the
    outward normal from the cup's lip ring (its radius, in the contact plane, ``margin`` m
    above it) hit nothing within ``clearance`` m. Unlike :func:`check_suction_approach` it
    looks only along the lip's cylinder: the shaft and the wider bellows are not checked, and
    something thinner than the gap between two rays passes.

    ``points`` (N, 3) world m; ``normals`` (N, 3) outward (normalised here)."""
    P = _cup_poses(end_effector, points, normals)
    if not len(P):
        return np.zeros(0, bool)
    p, n, t1, t2 = P[:, :3, 3], -P[:, :3, 0], P[:, :3, 1], P[:, :3, 2]
    a = np.linspace(0.0, 2 * np.pi, int(rays), endpoint=False)
    r = end_effector.spec.cup_radius
    ring = (np.cos(a)[None, :, None] * t1[:, None, :] + np.sin(a)[None, :, None] * t2[:, None, :])
    origins = p[:, None, :] + r * ring + margin * n[:, None, :]
    dirs = np.broadcast_to(n[:, None, :], origins.shape)
    dist, _, _ = geometry.cast_rays_raw(origins.reshape(-1, 3), dirs.reshape(-1, 3))
    return ~(dist.reshape(len(p), -1) <= clearance).any(axis=1)


def check_cup_approach(
    geometry: SceneGeometry,
    end_effector: EndEffector,
    points: np.ndarray,
    normals: np.ndarray,
    seal: SealConfig,
    tolerance: float = 5e-4,
) -> np.ndarray:
    """(N,) bool: the cup's approach check that ``seal.approach_check`` names — ``"swept"``
    (:func:`check_suction_approach`, with the collision ``tolerance``) or ``"ring_rays"``
    (:func:`check_suction_approach_rays`, ``seal.vertices_per_ring`` rays) — over
    ``seal.approach_clearance``. The one dispatch the labels, the judge and the predictors'
    depth check share."""
    if seal.approach_check == "ring_rays":
        return check_suction_approach_rays(geometry, end_effector, points, normals,
                                           seal.approach_clearance, rays=seal.vertices_per_ring)
    if seal.approach_check != "swept":
        raise ValueError(f"unknown approach check {seal.approach_check!r}; valid: swept, "
                         "ring_rays")
    return check_suction_approach(geometry, end_effector, points, normals,
                                  seal.approach_clearance, tolerance=tolerance)
