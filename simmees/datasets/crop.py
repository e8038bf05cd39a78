"""The workspace crop of the point-cloud datasets: which depth pixels may become sample points.

A frame of the paper's viewpoints (up to 10 m away) sees mostly floor, some of it 20 m away;
sampling its pixels uniformly gives clouds that are 97-99 % ground. :class:`WorkspaceCrop`
keeps, before resampling:

- **object pixels** (``instance_mask > 0``) whose world point lies in the workspace box:
  ``|x|, |y| <= workspace_half_extent + margin`` (the generation's workspace, 0.4 m by
  default, read from the dataset's config) and ``-margin <= z <= pile top + height`` (pile top
  = the highest point of the scene's fused object cloud, ``cloud/points``);
- **ground pixels** (``instance_mask == 0``) in that box whose world (x, y) lies within
  ``ground_radius`` of an object (the scene's fused object cloud, on a ``cell`` grid:
  a ground cell is kept when its centre is within ``ground_radius`` of the centre of a cell
  holding an object point); ``ground_radius=None`` keeps all the ground in the box.

World coordinates come from each pixel's depth and the frame's ``cam_pose`` (T_world_camera).
The per-scene part (the ground grid, the pile top) is computed once per process and kept in the
dataset's array cache; a frame only evaluates the pixels inside the image rectangle that holds
the visible objects' 2-D boxes and the projection of the kept ground (everything outside it
fails the rules anyway).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from simmees.datasets.base import SceneArrays

__all__ = ["WorkspaceCrop", "DEFAULT_CROP", "crop_tables", "crop_pixels"]


@dataclass(frozen=True)
class WorkspaceCrop:
    """Which pixels may become points (module docstring); all lengths in metres.

    Args:
        margin: added to the workspace box on every side (x, y and below the ground).
        height: kept above the highest object point of the scene.
        ground_radius: ground kept within this horizontal distance of an object (None: all
            the ground inside the box).
        cell: grid cell of the ground-near-objects test.
        half_extent: workspace half-size; None = the dataset's
            ``config.scene.workspace_half_extent`` (0.4 m in both presets).
    """

    margin: float = 0.05
    height: float = 0.10
    ground_radius: float | None = 0.03
    cell: float = 0.005
    half_extent: float | None = None

    def __post_init__(self) -> None:
        if self.margin < 0 or self.height < 0 or self.cell <= 0:
            raise ValueError(f"WorkspaceCrop needs margin, height >= 0 and cell > 0: {self}")
        if self.ground_radius is not None and self.ground_radius < 0:
            raise ValueError(f"ground_radius must be >= 0 or None, got {self.ground_radius}")


#: the crop the point-cloud datasets apply unless told otherwise
DEFAULT_CROP = WorkspaceCrop()

#: meta vector of :func:`crop_tables`: grid origin x0, y0 (m), cell (m), pile top z (m),
#: box half-size (m, margin included), z low, z high (m), then the world x / y range of the
#: kept ground cells (x lo, x hi, y lo, y hi; NaN when none is kept)
_X0, _Y0, _CELL, _TOP, _HALF, _ZLO, _ZHI, _KX0, _KX1, _KY0, _KY1 = range(11)


def _tables(cloud: np.ndarray, crop: WorkspaceCrop, half: float) -> tuple[np.ndarray, np.ndarray]:
    box = half + crop.margin
    xy = np.asarray(cloud, np.float64)[:, :2]
    top = float(np.max(cloud[:, 2])) if len(cloud) else 0.0
    cell = float(crop.cell)
    inside = np.all(np.abs(xy) <= box, axis=1)
    xy = xy[inside]
    if crop.ground_radius is None:  # the whole box
        lo = np.array([-box, -box])
        shape = (max(1, math.ceil(2 * box / cell)),) * 2
        grid = np.ones(shape, np.uint8)
    elif len(xy) == 0:
        lo, grid = np.array([-box, -box]), np.zeros((1, 1), np.uint8)
    else:
        pad = crop.ground_radius + cell
        lo = np.maximum(xy.min(axis=0) - pad, -box)
        hi = np.minimum(xy.max(axis=0) + pad, box)
        shape = tuple(int(n) for n in np.maximum(np.ceil((hi - lo) / cell), 1))
        idx = np.minimum(((xy - lo) / cell).astype(np.int64), np.array(shape) - 1)
        empty = np.ones(shape, bool)
        empty[idx[:, 0], idx[:, 1]] = False
        grid = (ndimage.distance_transform_edt(empty) * cell <= crop.ground_radius)
        grid = grid.astype(np.uint8)
    rows = np.flatnonzero(grid.any(axis=1))
    cols = np.flatnonzero(grid.any(axis=0))
    kept = ([lo[0] + cell * rows[0], lo[0] + cell * (rows[-1] + 1),
             lo[1] + cell * cols[0], lo[1] + cell * (cols[-1] + 1)] if len(rows) else [np.nan] * 4)
    meta = np.array([lo[0], lo[1], cell, top, box, -crop.margin, top + crop.height, *kept])
    framed = np.zeros((grid.shape[0] + 2, grid.shape[1] + 2), np.uint8)  # a border of "drop"
    framed[1:-1, 1:-1] = grid
    return meta, framed


def crop_tables(src: SceneArrays, crop: WorkspaceCrop, half_extent: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """(meta (7,) float64, ground grid (nx, ny) uint8) of one scene, cached per process."""
    half = float(crop.half_extent if crop.half_extent is not None else half_extent)
    made: list[tuple[np.ndarray, np.ndarray]] = []

    def make(i: int) -> np.ndarray:
        if not made:
            made.append(_tables(src.array("cloud/points"), crop, half))
        return made[0][i]

    key = ("crop", crop, half)
    meta = src.derived((*key, "meta"), lambda: make(0))
    return meta, src.derived((*key, "grid"), lambda: make(1))


def _roi(meta: np.ndarray, T_cw: np.ndarray, K: np.ndarray, boxes: np.ndarray,
         shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """(v0, v1, u0, u1): the image rectangle holding the visible objects' 2-D boxes and the
    projection of the kept ground cells (the whole image if one of their corners lies behind
    the camera)."""
    h, w = shape
    u0, v0, u1, v1 = w, h, -1, -1
    if not np.isnan(meta[_KX0]):
        corners = np.array([[x, y, 0.0] for x in meta[_KX0:_KX1 + 1]
                            for y in meta[_KY0:_KY1 + 1]])
        cam = corners @ T_cw[:3, :3].T + T_cw[:3, 3]
        if np.any(cam[:, 2] <= 1e-6):
            return 0, h, 0, w
        uv = cam[:, :2] / cam[:, 2:] * np.diag(K)[:2] + K[:2, 2]
        u0, v0 = np.floor(uv.min(axis=0)).astype(int)
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int)
    vis = boxes[boxes[:, 0] >= 0]
    if len(vis):
        u0, v0 = min(u0, int(vis[:, 0].min())), min(v0, int(vis[:, 1].min()))
        u1, v1 = max(u1, int(vis[:, 2].max())), max(v1, int(vis[:, 3].max()))
    return max(v0, 0), min(v1 + 1, h), max(u0, 0), min(u1 + 1, w)


def crop_pixels(padded: np.ndarray, mask: np.ndarray, K: np.ndarray, cam_pose: np.ndarray,
                boxes: np.ndarray, meta: np.ndarray, grid: np.ndarray,
                T_cw: np.ndarray | None = None) -> np.ndarray:
    """Sorted (n,) int64 flat indices into ``padded`` (the layout of
    :func:`~simmees.datasets.pointcloud.pad_depth`) of the pixels that have a return and pass
    the crop (module docstring; ``mask`` (h, w) the instance mask, ``K`` / ``cam_pose``
    (T_world_camera) of the frame, ``boxes`` (K, 4) its 2-D boxes, ``meta`` / ``grid`` from
    :func:`crop_tables`; ``T_cw`` the inverse of ``cam_pose`` when the caller has it)."""
    h, w = mask.shape
    stride = padded.shape[1]
    pose = np.asarray(cam_pose, np.float64)
    K = np.asarray(K, np.float64)
    v0, v1, u0, u1 = _roi(meta, np.linalg.inv(pose) if T_cw is None else T_cw, K, boxes, (h, w))
    if v0 >= v1 or u0 >= u1:
        return np.zeros(0, np.int64)
    d = padded[1 + v0:1 + v1, u0:u1]
    R, t = pose[:3, :3], pose[:3, 3]
    ru = (np.arange(u0, u1) - K[0, 2]) / K[0, 0]
    rv = (np.arange(v0, v1) - K[1, 2]) / K[1, 1]
    c = meta[_CELL]

    def cell(k: int, origin: float, n: int) -> np.ndarray:
        """Framed-grid index along world axis k per ROI pixel (int32): cell i at i + 1, and
        everything outside the grid on its border (0 or n - 1, both "drop"): truncation sends
        (-1, 0) to 0, and below that the negative values, as uint32, are clipped to n - 1."""
        a = (R[k, 0] * ru / c).astype(np.float32)
        b = ((R[k, 1] * rv + R[k, 2]) / c).astype(np.float32)
        g = np.add.outer(b, a)
        g *= d
        g += np.float32((t[k] - origin) / c + 1.0)
        ik = g.astype(np.int32).view(np.uint32)
        np.minimum(ik, np.uint32(n - 1), out=ik)
        return ik.view(np.int32)

    # ground: on a kept cell of the framed grid, with a return, not an object pixel
    nx, ny = grid.shape
    flat = cell(0, meta[_X0], nx)
    flat *= np.int32(ny)
    flat += cell(1, meta[_Y0], ny)
    keep = grid.ravel().take(flat).view(bool)
    has = d > 0
    obj = mask[v0:v1, u0:u1] != 0
    keep &= has
    keep &= ~obj
    # objects: inside the box, checked on the object pixels only
    obj &= has
    r, q = np.nonzero(obj)
    if len(r):
        z = d[r, q].astype(np.float64)
        x = (ru[q] * R[0, 0] + rv[r] * R[0, 1] + R[0, 2]) * z + t[0]
        y = (ru[q] * R[1, 0] + rv[r] * R[1, 1] + R[1, 2]) * z + t[1]
        zw = (ru[q] * R[2, 0] + rv[r] * R[2, 1] + R[2, 2]) * z + t[2]
        box = meta[_HALF]
        ok = (np.abs(x) <= box) & (np.abs(y) <= box) & (zw >= meta[_ZLO]) & (zw <= meta[_ZHI])
        keep[r[ok], q[ok]] = True
    i = np.flatnonzero(keep)
    rr, cc = np.divmod(i, u1 - u0)
    return (rr + (1 + v0)) * stride + (cc + u0)
