"""Depth image -> segmented, resampled camera-frame point cloud with normals (numpy only).

Resampling rule (:func:`resample_indices`): the candidate pixels are those with a depth return
(``depth > 0``; and ``depth <= max_depth`` when given) — objects and ground alike. With at least
``num_points`` of them, ``num_points`` distinct pixels are drawn uniformly without replacement;
with fewer, every candidate pixel is taken once and the remainder is drawn uniformly with
replacement, then the order is shuffled. The generator is the dataset's per-sample one, seeded
from (seed, epoch, index).

Normals (:func:`pixel_normals`): the cross product of the horizontal and vertical derivatives of
the back-projected depth image at the pixel, from depth differences to the neighbouring pixels
(central where both neighbours have a return within 10 % of the pixel's depth and the two
one-sided differences agree within a factor 2; otherwise the smaller usable one-sided difference,
as the other side lies across an edge; zero where no neighbour is usable), unit length,
oriented toward the camera (``n . p < 0``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simmees.datasets.base import CachedFile, SceneFrameDataset

__all__ = ["backproject", "resample_indices", "pixel_normals", "frame_cloud",
           "PointCloudDataset"]

MAX_JUMP = 0.1


def resample_indices(num_valid: int, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """``num_points`` indices into ``range(num_valid)`` by the rule in the module docstring."""
    if num_valid <= 0:
        raise ValueError("no pixel with a depth return to sample points from")
    if num_valid >= num_points:
        return rng.choice(num_valid, size=num_points, replace=False)
    extra = rng.integers(0, num_valid, size=num_points - num_valid)
    return rng.permutation(np.concatenate([np.arange(num_valid), extra]))


def backproject(u: np.ndarray, v: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels (column ``u``, row ``v``) at z-depth ``z`` (m) -> (n, 3) float32 camera points."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    x = (u - cx) * z / fx
    y = (v - cy) * z / fy
    return np.stack([x, y, z], axis=-1).astype(np.float32)


def _derivative(depth: np.ndarray, u: np.ndarray, v: np.ndarray, z: np.ndarray,
                du: int, dv: int) -> np.ndarray:
    """dz per pixel step along (du, dv) from the two neighbours: each is usable when it has a
    return within ``MAX_JUMP * z`` of ``z``; central difference when both are usable and agree
    (within a factor 2), else the smaller one-sided difference (the other side is across an
    edge), the only usable one, or 0 when none is."""
    h, w = depth.shape
    up, vp = u + du, v + dv
    um, vm = u - du, v - dv
    zp = depth[np.minimum(vp, h - 1), np.minimum(up, w - 1)]
    zm = depth[np.maximum(vm, 0), np.maximum(um, 0)]
    dp, dm = zp - z, z - zm
    tol = MAX_JUMP * z
    ok_p = (up < w) & (vp < h) & (zp > 0) & (np.abs(dp) <= tol)
    ok_m = (um >= 0) & (vm >= 0) & (zm > 0) & (np.abs(dm) <= tol)
    both = ok_p & ok_m
    agree = np.abs(dp - dm) <= 0.5 * np.maximum(np.abs(dp), np.abs(dm)) + 1e-7
    smaller = np.where(np.abs(dp) <= np.abs(dm), dp, dm)
    d = np.where(ok_p, dp, np.where(ok_m, dm, 0.0))
    d = np.where(both, np.where(agree, 0.5 * (dp + dm), smaller), d)
    return d.astype(np.float32)


def pixel_normals(depth: np.ndarray, K: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 3) float32 unit normals at pixels (column ``u``, row ``v``) of a z-depth image.

    With a = dz/du, b = dz/dv, the cross product of the back-projected pixel derivatives is
    parallel to ``(fx a, fy b, -(z + (u - cx) a + (v - cy) b))``; its dot product with the
    point is -z² < 0, so it always faces the camera."""
    fx, fy, cx, cy = (np.float32(K[0, 0]), np.float32(K[1, 1]), np.float32(K[0, 2]),
                      np.float32(K[1, 2]))
    z = depth[v, u].astype(np.float32)
    a = _derivative(depth, u, v, z, 1, 0)
    b = _derivative(depth, u, v, z, 0, 1)
    n = np.empty((len(u), 3), np.float32)
    n[:, 0] = fx * a
    n[:, 1] = fy * b
    n[:, 2] = -(z + (u.astype(np.float32) - cx) * a + (v.astype(np.float32) - cy) * b)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n


def frame_cloud(
    depth: np.ndarray, K: np.ndarray, instance_mask: np.ndarray, num_points: int,
    rng: np.random.Generator, rgb: np.ndarray | None = None, max_depth: float | None = None,
    normals: bool = True,
) -> dict[str, np.ndarray]:
    """The sampled cloud of one frame: ``points``/``normals`` (N, 3) float32 camera frame,
    ``colors`` (N, 3) float32 in [0, 1] (when ``rgb`` is given), ``point_instance`` (N,) int32
    (0 = ground/background, 1..K objects), ``point_pixel`` (N, 2) int32 (row, column)."""
    flat = depth.ravel()
    ok = flat > 0
    if max_depth is not None:
        ok &= flat <= max_depth
    valid = np.flatnonzero(ok)
    pix = valid[resample_indices(len(valid), int(num_points), rng)]
    h, w = depth.shape
    v, u = np.divmod(pix, w)
    points = backproject(u.astype(np.float64), v.astype(np.float64), flat[pix].astype(np.float64),
                         K)
    out = {"points": points}
    if normals:
        out["normals"] = pixel_normals(depth, K, u, v)
    if rgb is not None:
        out["colors"] = rgb.reshape(-1, 3)[pix].astype(np.float32) / np.float32(255.0)
    out["point_instance"] = instance_mask.ravel()[pix].astype(np.int32)
    out["point_pixel"] = np.stack([v, u], axis=1).astype(np.int32)
    return out


class PointCloudDataset(SceneFrameDataset):
    """Base of the point-cloud datasets: the cloud part of a sample plus the camera.

    Sample keys (N = ``num_points``): ``points`` (N, 3) float32 m, camera frame (OpenCV: x right,
    y down, z forward); ``normals`` (N, 3) float32 unit, toward the camera; ``colors`` (N, 3)
    float32 in [0, 1]; ``point_instance`` (N,) int32 (0 = ground/background, 1..K);
    ``point_pixel`` (N, 2) int32 (row, column); ``K`` (3, 3) float32; ``cam_pose`` (4, 4)
    float32 T_world_camera; ``meta`` (dict, see :meth:`meta`). Subclasses add labels.

    Extra args: ``num_points`` (default 20000), ``max_depth`` (m, None = every return),
    ``colors`` / ``normals`` (False skips reading RGB / computing normals),
    ``min_visible_pixels`` (an object's labels are included when at least this many of its
    pixels are visible in the frame).
    """

    def __init__(
        self, root, split: str = "train", num_points: int = 20000, transforms: Any = None,
        seed: int = 0, max_depth: float | None = None, colors: bool = True,
        normals: bool = True, min_visible_pixels: int = 1, **kwargs: Any,
    ) -> None:
        if int(num_points) < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        super().__init__(root, split, transforms=transforms, seed=seed, **kwargs)
        self.num_points = int(num_points)
        self.max_depth = max_depth
        self.colors = bool(colors)
        self.normals = bool(normals)
        self.min_visible_pixels = int(min_visible_pixels)

    def _cloud(self, index: int) -> tuple[dict[str, Any], CachedFile, np.ndarray, np.ndarray]:
        """(sample with the cloud, open file, visible instance ids, T_camera_world)."""
        scene, frame = self.locate(index)
        f = self._file(scene)
        depth = f.read("frames/depth", frame)
        K = f.read("frames/K", frame)
        cam_pose = f.read("frames/cam_pose", frame)
        try:
            sample: dict[str, Any] = frame_cloud(
                depth, K, f.read("frames/instance_mask", frame), self.num_points,
                self.rng(index, 0), rgb=f.read("frames/rgb", frame) if self.colors else None,
                max_depth=self.max_depth, normals=self.normals)
        except ValueError as exc:
            raise ValueError(f"scene {scene} frame {frame}: {exc}") from None
        sample["K"] = K.astype(np.float32)
        sample["cam_pose"] = cam_pose.astype(np.float32)
        vis = f.read("frames/visible_pixels", frame)
        visible = np.flatnonzero(vis >= max(1, self.min_visible_pixels)).astype(np.int32) + 1
        return sample, f, visible, np.linalg.inv(cam_pose)

    def _repr_extra(self) -> list[str]:
        return [f"num_points={self.num_points}, max_depth={self.max_depth}"]
