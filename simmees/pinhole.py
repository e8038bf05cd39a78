"""Pinhole camera geometry, the one home of projection and back-projection (numpy only).

Conventions (docs/conventions.md): OpenCV optical frame (x right, y down, z forward); ``K`` is
the 3x3 intrinsic matrix; ``cam_pose`` is T_world_camera (camera-to-world, 4x4); pixel
(column ``u``, row ``v``) has its centre at integer coordinates; depth is metric z-depth, 0 = no
return. Argument order everywhere: what is mapped first, then ``K``, then ``cam_pose``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rigid_inverse", "pixel_slopes", "pixel_rays", "backproject", "depth_to_points",
           "project"]


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """(4, 4) float64 inverse of the rigid transform ``T`` (R^T, -R^T t), in closed form."""
    T = np.asarray(T, np.float64)
    out = np.zeros((4, 4))
    Rt = T[:3, :3].T
    out[:3, :3] = Rt
    out[:3, 3] = -(Rt @ T[:3, 3])
    out[3, 3] = 1.0
    return out


def pixel_slopes(K: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(W,) and (H,) float64 camera-frame ray slopes x / z of each column and y / z of each
    row, through the pixel centres."""
    xs = (np.arange(width) - K[0, 2]) / K[0, 0]
    ys = (np.arange(height) - K[1, 2]) / K[1, 1]
    return xs, ys


def pixel_rays(K: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(n, 3) float64 camera-frame ray directions with z = 1 through pixels (``rows``,
    ``cols``)."""
    rows, cols = np.asarray(rows), np.asarray(cols)
    return np.stack([(cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1],
                     np.ones(rows.shape)], axis=-1)


def backproject(u: np.ndarray, v: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels (column ``u``, row ``v``) at z-depth ``z`` (m) -> (..., 3) float32 camera points,
    computed in the inputs' precision and rounded once (the Datasets' hot path)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    u, v, z = np.asarray(u), np.asarray(v), np.asarray(z)
    out = np.empty((*np.broadcast_shapes(u.shape, v.shape, z.shape), 3), np.float32)
    out[..., 0] = (u - cx) * z / fx
    out[..., 1] = (v - cy) * z / fy
    out[..., 2] = z
    return out


def depth_to_points(depth: np.ndarray, K: np.ndarray,
                    cam_pose: np.ndarray | None = None) -> np.ndarray:
    """Back-project a (H, W) z-depth image (metres, 0 = no return).

    Returns (N, 3) float64 points of the N pixels with depth > 0, in row-major pixel order
    (``np.nonzero(depth > 0)``), in the camera frame, or the world frame when ``cam_pose`` is
    given.
    """
    depth = np.asarray(depth)
    rows, cols = np.nonzero(depth > 0)
    pts = pixel_rays(K, rows, cols) * depth[rows, cols].astype(np.float64)[:, None]
    if cam_pose is not None:
        pts = pts @ np.asarray(cam_pose)[:3, :3].T + np.asarray(cam_pose)[:3, 3]
    return pts


def project(points: np.ndarray, K: np.ndarray,
            cam_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) world points: (N, 2) float64 pixel coordinates (u = column, v = row) and
    (N,) z-depth in metres (<= 0 behind the camera)."""
    T_cw = np.linalg.inv(np.asarray(cam_pose, dtype=np.float64))
    pc = np.asarray(points, dtype=np.float64) @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc[:, :2] / z[:, None]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return uv, z
