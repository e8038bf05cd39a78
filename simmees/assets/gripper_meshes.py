"""Convex building blocks for the end-effector models (all lengths in metres).

Every function returns a closed, outward-wound convex :class:`trimesh.Trimesh`; a gripper link is
a list of such pieces and its detailed mesh is their concatenation. Axes follow the grasp frame of
``simmees.assets.end_effectors`` (x = approach, y = closing, z = x × y).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

__all__ = [
    "hull",
    "box",
    "chamfered_box",
    "cylinder_x",
    "frustum_x",
    "bellows_x",
    "mirror_y",
    "translate",
    "components_as_hulls",
]


def hull(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull of ``points`` (P, 3) as a watertight mesh."""
    return trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64))


def _corners(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    idx = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    return np.where(idx == 0, lo_a, hi_a)


def box(lo: Sequence[float], hi: Sequence[float]) -> trimesh.Trimesh:
    """Axis-aligned box with corners ``lo`` and ``hi`` (each (3,))."""
    return hull(_corners(lo, hi))


def chamfered_box(
    lo: Sequence[float], hi: Sequence[float], chamfer: float, axes: Sequence[int] = (0, 1, 2)
) -> trimesh.Trimesh:
    """Box whose edges parallel to none of ``axes``' complements are bevelled by ``chamfer``.

    ``axes`` lists the axes whose edges are chamfered (an edge along axis a is bevelled when both
    other axes are in ``axes``); the default bevels every edge.
    """
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    pts = []
    centre = 0.5 * (lo_a + hi_a)
    for c in _corners(lo_a, hi_a):
        inward = np.sign(centre - c)
        for a in axes:
            p = c.copy()
            for b in axes:
                if b != a:
                    p[b] += inward[b] * chamfer
            pts.append(p)
    return hull(np.array(pts))


def _ring_x(radius: float, x: float, sections: int) -> np.ndarray:
    ang = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    return np.stack([np.full(sections, x), radius * np.cos(ang), radius * np.sin(ang)], axis=1)


def frustum_x(
    r0: float, r1: float, x0: float, x1: float, sections: int = 32, centre: Sequence[float] = (0, 0)
) -> trimesh.Trimesh:
    """Truncated cone along x: radius r0 at x0, r1 at x1; axis at (y, z) = ``centre``."""
    pts = np.concatenate([_ring_x(r0, x0, sections), _ring_x(r1, x1, sections)])
    pts[:, 1] += centre[0]
    pts[:, 2] += centre[1]
    return hull(pts)


def cylinder_x(
    radius: float, x0: float, x1: float, sections: int = 32, centre: Sequence[float] = (0, 0)
) -> trimesh.Trimesh:
    """Cylinder along x from ``x0`` to ``x1`` with its axis at (y, z) = ``centre``."""
    return frustum_x(radius, radius, x0, x1, sections, centre)


def bellows_x(
    lip_radius: float, height: float, folds: int, x_lip: float = 0.0, sections: int = 32
) -> list[trimesh.Trimesh]:
    """Convex frusta of a bellows cup whose lip (radius ``lip_radius``) lies in the plane x = x_lip.

    The cup grows towards −x (back to the wrist) by ``height``: a flared lip, then ``folds``
    convolutions alternating between the full radius and 0.72 of it, ending on a neck of half the
    lip radius. Consecutive frusta share their boundary rings, so their union is one solid.
    """
    if folds < 1:
        raise ValueError(f"a bellows cup needs at least one fold, got {folds}")
    n = 2 * folds + 1
    xs = x_lip - np.linspace(0.0, height, n + 1)
    radii = [lip_radius]
    for i in range(1, n):
        radii.append(0.72 * lip_radius if i % 2 == 1 else 0.97 * lip_radius)
    radii.append(0.5 * lip_radius)
    return [
        frustum_x(radii[i], radii[i + 1], xs[i], xs[i + 1], sections) for i in range(n)
    ]


def mirror_y(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Mirror image through the plane y = 0 (faces re-wound so normals stay outward)."""
    verts = mesh.vertices.copy()
    verts[:, 1] *= -1.0
    return trimesh.Trimesh(verts, mesh.faces[:, ::-1].copy(), process=False)


def translate(mesh: trimesh.Trimesh, offset: Sequence[float]) -> trimesh.Trimesh:
    """A translated copy of ``mesh``."""
    out = mesh.copy()
    out.apply_translation(np.asarray(offset, dtype=np.float64))
    return out


def components_as_hulls(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """Convex hull of every connected component of ``mesh`` (user meshes: one piece each)."""
    parts = mesh.split(only_watertight=False)
    if len(parts) == 0:
        parts = [mesh]
    return [hull(p.vertices) for p in parts if len(p.vertices) >= 4]
