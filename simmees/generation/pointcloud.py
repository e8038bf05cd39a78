"""Point clouds: depth back-projection, exact-normal ray casting, segmented and fused clouds.

Frames follow design.md §2 (OpenCV camera, ``cam_pose`` = T_world_camera, metres). Normals come
from the true triangle meshes: pixel rays are cast against the scene's world-frame meshes with
open3d's ``RaycastingScene`` and the hit triangle's face normal is taken, oriented toward the
camera (= outward for every visible point of a closed mesh).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import trimesh

from simmees.config import Config, FrameConfig
from simmees.generation.geometry import ray_threads

log = logging.getLogger(__name__)

__all__ = [
    "MeshRaycaster",
    "pixel_directions",
    "depth_to_points",
    "segmented_cloud",
    "voxel_downsample",
    "overview_poses",
    "fused_object_cloud",
]

#: half extent (m) of the ground square z = 0 used in ray casts and in the frames' analytic ground
#: (render.ground_depth)
GROUND_HALF_EXTENT = 20.0


class MeshRaycaster:
    """Rays against world-frame triangle meshes (instance i + 1 = ``meshes[i]``) and, unless
    ``ground_half_extent`` is None, the ground square z = 0 (instance 0)."""

    def __init__(
        self,
        meshes: Sequence[trimesh.Trimesh],
        ground_half_extent: float | None = GROUND_HALF_EXTENT,
    ) -> None:
        import open3d as o3d

        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene()
        ids: list[int] = []
        if ground_half_extent is not None:
            g = float(ground_half_extent)
            verts = np.array([[-g, -g, 0], [g, -g, 0], [g, g, 0], [-g, g, 0]], dtype=np.float32)
            self._add(verts, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32))
            ids.append(0)
        for i, mesh in enumerate(meshes):
            self._add(np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32))
            ids.append(i + 1)
        #: open3d geometry id -> instance id; an extra last entry -1 for misses
        self._instance = np.array(ids + [-1], dtype=np.int32)

    def _add(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        o3c = self._o3d.core
        self._scene.add_triangles(o3c.Tensor(vertices), o3c.Tensor(faces))

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> dict[str, np.ndarray]:
        """First hits of (N, 3) rays (directions need not be unit; ``t`` is in their units).

        Returns ``t`` (N,) float64 (inf on a miss), ``instance`` (N,) int32 (-1 miss, 0 ground,
        1..K objects) and ``normal`` (N, 3) float64 unit face normals of the hit triangles as
        wound in the mesh (zeros on a miss).
        """
        o3c = self._o3d.core
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        out = self._scene.cast_rays(o3c.Tensor(rays), nthreads=ray_threads())
        t = out["t_hit"].numpy().astype(np.float64)
        geom = out["geometry_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t)
        geom = np.where(hit, geom, len(self._instance) - 1)
        normal = out["primitive_normals"].numpy().astype(np.float64)
        normal[~hit] = 0.0
        return {"t": t, "instance": self._instance[geom], "normal": normal}

    def occluded(
        self, origins: np.ndarray, directions: np.ndarray, tfar: float = 1.0
    ) -> np.ndarray:
        """(N,) bool: does anything lie on origin + t direction, t in (0, tfar)?"""
        o3c = self._o3d.core
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        return self._scene.test_occlusions(o3c.Tensor(rays), tnear=0.0, tfar=float(tfar),
                                           nthreads=ray_threads()).numpy()


def pixel_directions(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W, 3) float64 camera-frame ray directions with z = 1 through every pixel centre."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = np.empty((height, width, 3))
    d[..., 0] = (u - K[0, 2]) / K[0, 0]
    d[..., 1] = (v - K[1, 2]) / K[1, 1]
    d[..., 2] = 1.0
    return d


def depth_to_points(
    depth: np.ndarray, K: np.ndarray, cam_pose: np.ndarray | None = None
) -> np.ndarray:
    """Back-project a (H, W) float32 z-depth image (metres, 0 = no return).

    Returns (N, 3) float64 points of the N pixels with depth > 0, in row-major pixel order
    (``np.nonzero(depth > 0)``), in the camera frame, or the world frame when ``cam_pose`` is given.
    """
    depth = np.asarray(depth)
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    pts = np.stack(
        [(cols - K[0, 2]) / K[0, 0] * z, (rows - K[1, 2]) / K[1, 1] * z, z], axis=1
    )
    if cam_pose is not None:
        pts = pts @ np.asarray(cam_pose)[:3, :3].T + np.asarray(cam_pose)[:3, 3]
    return pts


def _camera_rays(K: np.ndarray, cam_pose: np.ndarray, rows: np.ndarray, cols: np.ndarray):
    d_cam = np.stack(
        [(cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1], np.ones(len(rows))], axis=1
    )
    d_world = d_cam @ np.asarray(cam_pose)[:3, :3].T
    origins = np.broadcast_to(np.asarray(cam_pose)[:3, 3], d_world.shape)
    return origins, d_world


def segmented_cloud(
    depth: np.ndarray,
    K: np.ndarray,
    cam_pose: np.ndarray,
    instance_mask: np.ndarray,
    raycaster: MeshRaycaster,
    rgb: np.ndarray | None = None,
    world_frame: bool = False,
    objects_only: bool = True,
) -> dict[str, np.ndarray]:
    """One frame's segmented point cloud with exact mesh normals.

    Args:
        depth: (H, W) float32 z-depth (m); instance_mask: (H, W) instance ids; rgb: (H, W, 3) uint8.
        raycaster: a :class:`MeshRaycaster` of the scene,
            ``MeshRaycaster(scene.instance_meshes(lib))``.
        world_frame: points/normals in the world frame instead of the camera frame.
        objects_only: drop ground pixels (instance 0).

    Returns ``points`` (N, 3) float64 (from the depth image), ``normals`` (N, 3) float64 unit,
    facing the camera, ``instance_ids`` (N,) int32, ``pixels`` (N, 2) int64 (row, col) and, with
    ``rgb``, ``colors`` (N, 3) uint8.
    """
    valid = depth > 0
    if objects_only:
        valid &= instance_mask > 0
    rows, cols = np.nonzero(valid)
    z = depth[rows, cols].astype(np.float64)
    origins, dirs = _camera_rays(K, cam_pose, rows, cols)
    hit = raycaster.cast(origins, dirs)
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    normals = np.where(np.isfinite(hit["t"])[:, None], hit["normal"], -unit)
    normals *= -np.sign(np.sum(normals * unit, axis=1, keepdims=True) + 1e-300)
    pts_world = origins + dirs * z[:, None]
    R = np.asarray(cam_pose)[:3, :3]
    if world_frame:
        points = pts_world
    else:
        points = np.stack(
            [(cols - K[0, 2]) / K[0, 0] * z, (rows - K[1, 2]) / K[1, 1] * z, z], axis=1
        )
        normals = normals @ R
    out = {
        "points": points,
        "normals": normals,
        "instance_ids": instance_mask[rows, cols].astype(np.int32),
        "pixels": np.stack([rows, cols], axis=1),
    }
    if rgb is not None:
        out["colors"] = rgb[rows, cols]
    return out


def voxel_downsample(
    points: np.ndarray, normals: np.ndarray, instance_ids: np.ndarray, voxel: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Average points and normals per (instance, voxel) cell; deterministic (lexicographic cell
    order). Returns (M, 3) float64 points, (M, 3) unit normals, (M,) int32 instance ids."""
    if len(points) == 0:
        return points.reshape(0, 3), normals.reshape(0, 3), instance_ids.astype(np.int32)
    cells = np.floor(points / voxel).astype(np.int64)
    key = np.concatenate([instance_ids.astype(np.int64)[:, None], cells], axis=1)
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    count = np.bincount(inverse, minlength=len(uniq)).astype(np.float64)[:, None]
    p = np.stack([np.bincount(inverse, points[:, k], len(uniq)) for k in range(3)], 1) / count
    n = np.stack([np.bincount(inverse, normals[:, k], len(uniq)) for k in range(3)], 1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return p, n, uniq[:, 0].astype(np.int32)


def overview_poses(n_views: int, distance: float, target: np.ndarray) -> list[np.ndarray]:
    """``n_views`` fixed T_world_camera looking at ``target``: one straight above, the others on
    a ring at 45 deg from the vertical, evenly spread in azimuth."""
    from simmees.generation.cameras import spherical_camera_pose

    poses = [spherical_camera_pose(distance, 0.0, 0.0, target)]
    ring = max(n_views - 1, 0)
    for k in range(ring):
        poses.append(spherical_camera_pose(distance, np.pi / 4, 2 * np.pi * k / ring, target))
    return poses[:n_views]


def fused_object_cloud(
    scene, library, config: FrameConfig | Config | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scene's fused multi-view object cloud, world frame (feeds candidate sampling).

    ``config.fused_views`` nominal-intrinsics cameras (:func:`overview_poses`) at
    ``fused_view_distance`` from the centre of the pile's bounds cast every pixel ray against the
    true meshes (the exact equivalent of back-projecting their depth images); object hits keep
    their face normals oriented toward the camera that saw them (outward), and the union is
    voxel-averaged per instance at ``fused_voxel_size``.

    Returns ``points`` (N, 3) float64, ``normals`` (N, 3) float64 unit outward, ``instance_ids``
    (N,) int32 in 1..K.
    """
    from simmees.generation.cameras import nominal_intrinsics

    cfg = config.frames if isinstance(config, Config) else (config or FrameConfig())
    meshes = scene.instance_meshes(library)
    if not meshes:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int32)
    bounds = np.array([m.bounds for m in meshes])
    target = 0.5 * (bounds[:, 0].min(axis=0) + bounds[:, 1].max(axis=0))
    caster = MeshRaycaster(meshes)
    K = nominal_intrinsics(cfg.camera)
    w, h = cfg.camera.width, cfg.camera.height
    rows, cols = (a.ravel() for a in np.mgrid[0:h, 0:w])
    pts, nrm, ids = [], [], []
    for pose in overview_poses(cfg.fused_views, cfg.fused_view_distance, target):
        origins, dirs = _camera_rays(K, pose, rows, cols)
        hit = caster.cast(origins, dirs)
        keep = hit["instance"] > 0
        n = hit["normal"][keep]
        d = dirs[keep]
        n *= -np.sign(np.sum(n * d, axis=1, keepdims=True) + 1e-300)
        pts.append(origins[keep] + d * hit["t"][keep, None])
        nrm.append(n)
        ids.append(hit["instance"][keep])
    p, n, i = voxel_downsample(
        np.concatenate(pts), np.concatenate(nrm), np.concatenate(ids), cfg.fused_voxel_size
    )
    log.debug("scene %d: fused cloud of %d points from %d views", scene.scene_id, len(p),
              cfg.fused_views)
    return p, n, i
