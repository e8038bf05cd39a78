"""Depth image -> segmented, resampled camera-frame point cloud with normals (numpy only).

Resampling rule (:func:`resample_indices`): the candidate pixels are those with a depth return
(``depth > 0``; and ``depth <= max_depth`` when given) that pass the dataset's workspace crop
(:class:`~simmees.datasets.crop.WorkspaceCrop`, on by default; ``crop=None`` keeps every return,
objects and ground alike). With at least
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

import h5py
import numpy as np

from simmees.datasets.base import SceneArrays, SceneFrameDataset
from simmees.datasets.crop import DEFAULT_CROP, WorkspaceCrop, crop_pixels, crop_tables
from simmees.datasets.dense import DEFAULT_DENSE, DenseLabels, jaw_classes
from simmees.datasets.format import scene_filename
from simmees.pinhole import backproject, rigid_inverse

__all__ = ["backproject", "resample_indices", "rigid_inverse", "pixel_normals", "frame_cloud",
           "pad_depth", "padded_cloud", "PointCloudDataset"]

MAX_JUMP = 0.1
#: key of :func:`padded_cloud`'s output holding (unique points, their instances, index) when
#: pixels repeat; the datasets compute per-point labels on the unique points and pop it
UNIQUE = "_unique"
#: key holding T_camera_world (float64) between :meth:`PointCloudDataset._cloud` and ``_finish``
_T_CW = "_T_cw"


def resample_indices(num_valid: int, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """``num_points`` indices into ``range(num_valid)`` by the rule in the module docstring."""
    if num_valid <= 0:
        raise ValueError("no pixel with a depth return to sample points from")
    if num_valid >= num_points:
        return rng.choice(num_valid, size=num_points, replace=False)
    out = np.empty(num_points, np.int64)
    out[:num_valid] = np.arange(num_valid)
    out[num_valid:] = rng.integers(0, num_valid, size=num_points - num_valid)
    rng.shuffle(out)  # what rng.permutation does, without its copy (the same draws)
    return out


def pad_depth(depth: np.ndarray) -> np.ndarray:
    """``depth`` (h, w) inside a zero border: (h + 2, w + 1), pixel (v, u) at [v + 1, u].

    Raveled, the neighbours of padded flat index ``q`` are ``q ± 1`` (row) and ``q ± (w + 1)``
    (column); off the image they land on the zero border (row 0, row h + 1, column w, which is
    also left of column 0 of the next row), which has no return."""
    h, w = depth.shape
    out = np.empty((h + 2, w + 1), depth.dtype)
    _zero_border(out)
    out[1:h + 1, :w] = depth
    return out


def _zero_border(padded: np.ndarray) -> None:
    padded[0] = 0
    padded[-1] = 0
    padded[:, -1] = 0


def _derivative(flat: np.ndarray, q: np.ndarray, z: np.ndarray, step: int) -> np.ndarray:
    """dz per pixel step from the neighbours ``q ± step`` of the padded flat depth (see
    :func:`pad_depth`): each is usable when it has a return within ``MAX_JUMP * z`` of ``z``;
    central difference when both are usable and agree (within a factor 2), else the smaller
    one-sided difference (the other side is across an edge), the only usable one, or 0 when
    none is."""
    zp = flat.take(q + step)
    zm = flat.take(q - step)
    dp = zp - z
    dm = z - zm
    tol = MAX_JUMP * z
    adp = np.abs(dp)
    adm = np.abs(dm)
    ok_p = (adp <= tol) & (zp > 0)
    ok_m = (adm <= tol) & (zm > 0)
    both = ok_p & ok_m
    use_p = ok_p & ~(both & (adm < adp))  # the only usable side, or the smaller of the two
    out = np.where(use_p, dp, np.where(ok_m, dm, 0.0))
    central = np.abs(dp - dm) <= 0.5 * np.maximum(adp, adm) + 1e-7
    central &= both
    np.copyto(out, 0.5 * (dp + dm), where=central)
    return out.astype(np.float32, copy=False)


def _normals_padded(flat: np.ndarray, stride: int, q: np.ndarray, u: np.ndarray, v: np.ndarray,
                    K: np.ndarray) -> np.ndarray:
    fx, fy, cx, cy = (np.float32(K[0, 0]), np.float32(K[1, 1]), np.float32(K[0, 2]),
                      np.float32(K[1, 2]))
    z = flat.take(q).astype(np.float32, copy=False)
    a = _derivative(flat, q, z, 1)
    b = _derivative(flat, q, z, stride)
    nx = fx * a
    ny = fy * b
    nz = -(z + (u.astype(np.float32) - cx) * a + (v.astype(np.float32) - cy) * b)
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)  # = np.linalg.norm(n, axis=1), same rounding
    n = np.empty((len(q), 3), np.float32)
    np.divide(nx, norm, out=n[:, 0])
    np.divide(ny, norm, out=n[:, 1])
    np.divide(nz, norm, out=n[:, 2])
    return n


def pixel_normals(depth: np.ndarray, K: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 3) float32 unit normals at pixels (column ``u``, row ``v``) of a z-depth image.

    With a = dz/du, b = dz/dv, the cross product of the back-projected pixel derivatives is
    parallel to ``(fx a, fy b, -(z + (u - cx) a + (v - cy) b))``; its dot product with the
    point is -z² < 0, so it always faces the camera."""
    u, v = np.asarray(u), np.asarray(v)
    w = depth.shape[1]
    q = (v + 1) * (w + 1) + u
    return _normals_padded(pad_depth(depth).ravel(), w + 1, q, u, v, K)


def padded_cloud(
    padded: np.ndarray, K: np.ndarray, instance_mask: np.ndarray, num_points: int,
    rng: np.random.Generator, rgb: np.ndarray | None = None, max_depth: float | None = None,
    normals: bool = True, pixels: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """:func:`frame_cloud` of the depth image inside ``padded`` (the layout of
    :func:`pad_depth`; its border must be zero), without copying the image; ``pixels`` (sorted
    flat indices into ``padded`` of pixels with a return,
    :func:`~simmees.datasets.crop.crop_pixels`) limits the candidate pixels."""
    stride = padded.shape[1]
    w = stride - 1
    flat = padded.ravel()
    if pixels is not None:
        cand = pixels if max_depth is None else pixels[flat.take(pixels) <= max_depth]
        count = len(cand)
        idx = resample_indices(count, int(num_points), rng)
        if count < num_points:  # every candidate is drawn: compute each once, then repeat
            q = cand
        else:
            q, idx = cand[idx], None
        v, u = np.divmod(q, stride)
        v -= 1
        pix = v * w + u
        out = _gather(flat, stride, q, u, v, pix, K, instance_mask, rgb, normals)
        if idx is not None:
            uniq = out
            out = {k: np.take(a, idx, axis=0) for k, a in uniq.items()}
            out[UNIQUE] = (uniq["points"], uniq["point_instance"], idx)
        return out
    # the border has no return, so the valid pixels keep their raster order
    ok = flat > 0
    if max_depth is not None:
        ok &= flat <= max_depth
    count = int(np.count_nonzero(ok))
    if count == (padded.shape[0] - 2) * w:  # every pixel has a return: no index list needed
        pix = resample_indices(count, int(num_points), rng)
        v, u = np.divmod(pix, w)
        q = (v + 1) * stride + u
    else:
        q = np.flatnonzero(ok)[resample_indices(count, int(num_points), rng)]
        v, u = np.divmod(q, stride)
        v -= 1
        pix = v * w + u
    return _gather(flat, stride, q, u, v, pix, K, instance_mask, rgb, normals)


def _gather(flat: np.ndarray, stride: int, q: np.ndarray, u: np.ndarray, v: np.ndarray,
            pix: np.ndarray, K: np.ndarray, instance_mask: np.ndarray, rgb: np.ndarray | None,
            normals: bool) -> dict[str, np.ndarray]:
    """The cloud at padded flat indices ``q`` (pixel column ``u``, row ``v``, image flat
    index ``pix``)."""
    out = {"points": backproject(u.astype(np.float64), v.astype(np.float64),
                                 flat[q].astype(np.float64), K)}
    if normals:
        out["normals"] = _normals_padded(flat, stride, q, u, v, K)
    if rgb is not None:
        colors = np.take(np.asarray(rgb).reshape(-1, 3), pix, axis=0).astype(np.float32)
        colors /= np.float32(255.0)
        out["colors"] = colors
    out["point_instance"] = np.take(instance_mask.reshape(-1), pix).astype(np.int32)
    pp = np.empty((len(q), 2), np.int32)
    pp[:, 0] = v
    pp[:, 1] = u
    out["point_pixel"] = pp
    return out


def frame_cloud(
    depth: np.ndarray, K: np.ndarray, instance_mask: np.ndarray, num_points: int,
    rng: np.random.Generator, rgb: np.ndarray | None = None, max_depth: float | None = None,
    normals: bool = True,
) -> dict[str, np.ndarray]:
    """The sampled cloud of one frame: ``points``/``normals`` (N, 3) float32 camera frame,
    ``colors`` (N, 3) float32 in [0, 1] (when ``rgb`` is given), ``point_instance`` (N,) int32
    (0 = ground/background, 1..K objects), ``point_pixel`` (N, 2) int32 (row, column)."""
    return padded_cloud(pad_depth(np.asarray(depth)), K, instance_mask, num_points, rng,
                        rgb=rgb, max_depth=max_depth, normals=normals)


class PointCloudDataset(SceneFrameDataset):
    """Base of the point-cloud datasets: the cloud part of a sample plus the camera.

    Sample keys (N = ``num_points``): ``points`` (N, 3) float32 m, camera frame (OpenCV: x right,
    y down, z forward); ``normals`` (N, 3) float32 unit, toward the camera; ``colors`` (N, 3)
    float32 in [0, 1]; ``point_instance`` (N,) int32 (0 = ground/background, 1..K);
    ``point_pixel`` (N, 2) int32 (row, column); ``K`` (3, 3) float32; ``cam_pose`` (4, 4)
    float32 T_world_camera; ``meta`` (dict, see :meth:`meta`). Subclasses add labels.

    Extra args: ``num_points`` (default 20000), ``crop`` (a
    :class:`~simmees.datasets.crop.WorkspaceCrop`, default ``WorkspaceCrop()``; None = every
    return), ``min_object_points`` (frames with fewer object pixels, ``visible_pixels`` summed,
    are left out of the index; 0 = keep all, the scene files' ``visible_pixels`` are read once
    in ``__init__`` otherwise), ``max_depth`` (m, None = every return), ``colors`` /
    ``normals`` (False skips reading RGB / computing normals), ``min_visible_pixels`` (an
    object's labels are included when at least this many of its pixels are visible).
    """

    def __init__(
        self, root, split: str = "train", num_points: int = 20000, transforms: Any = None,
        seed: int = 0, max_depth: float | None = None, colors: bool = True,
        normals: bool = True, min_visible_pixels: int = 1,
        crop: WorkspaceCrop | None = DEFAULT_CROP, min_object_points: int = 0,
        dense_labels: DenseLabels | None = DEFAULT_DENSE, **kwargs: Any,
    ) -> None:
        if int(num_points) < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        if crop is not None and not isinstance(crop, WorkspaceCrop):
            raise TypeError(f"crop must be a WorkspaceCrop or None, got {crop!r}")
        if dense_labels is not None and not isinstance(dense_labels, DenseLabels):
            raise TypeError(f"dense_labels must be a DenseLabels or None, got {dense_labels!r}")
        super().__init__(root, split, transforms=transforms, seed=seed, **kwargs)
        self.num_points = int(num_points)
        self.max_depth = max_depth
        self.colors = bool(colors)
        self.normals = bool(normals)
        self.min_visible_pixels = int(min_visible_pixels)
        self.crop = crop
        self.dense_labels = dense_labels
        self.workspace_half_extent = float(
            self.config.get("scene", {}).get("workspace_half_extent", 0.4))
        self.min_object_points = int(min_object_points)
        if self.min_object_points > 0:
            self._drop_small_frames()

    def _drop_small_frames(self) -> None:
        """Leave frames with fewer than ``min_object_points`` object pixels out of the index
        (reads each scene's ``frames/visible_pixels`` once; no handle is kept)."""
        if len(self._scene_of) == 0:
            return
        keep = np.ones(len(self._scene_of), bool)
        starts = np.flatnonzero(np.r_[True, self._scene_of[1:] != self._scene_of[:-1]])
        ends = np.r_[starts[1:], len(self._scene_of)]
        for a, b in zip(starts, ends, strict=True):  # one run of samples per scene
            sid = int(self._scene_of[a])
            with h5py.File(self.root / "scenes" / scene_filename(sid), "r") as f:
                vis = np.asarray(f["frames/visible_pixels"][()])
            counts = vis.sum(axis=1) if vis.ndim == 2 else np.zeros(len(vis))
            keep[a:b] = counts[self._frame_of[a:b]] >= self.min_object_points
        self._scene_of, self._frame_of = self._scene_of[keep], self._frame_of[keep]

    def _frame(self, src: SceneArrays, key: str, frame: int, padded: bool = False) -> np.ndarray:
        """Image ``key`` of ``frame`` in this thread's buffer for it (the depth inside the zero
        border of :func:`pad_depth`, read in place)."""
        ds = src.file.dataset(f"frames/{key}")
        shape = tuple(ds.shape[1:])
        if not padded:
            return src.read_frame(f"frames/{key}", frame, self._buffer(key, shape, ds.dtype))
        h, w = shape
        buf = self._buffer(key, (h + 2, w + 1), ds.dtype)
        _zero_border(buf)
        return src.read_frame(f"frames/{key}", frame, buf, (1, 0))

    def _cloud(self, index: int) -> tuple[dict[str, Any], SceneArrays, np.ndarray, np.ndarray]:
        """(sample with the cloud, the scene's arrays, visible instance ids, T_camera_world)."""
        scene, frame = self.locate(index)
        src = self._scene(scene)
        K = src.array("frames/K")[frame]
        cam_pose = src.array("frames/cam_pose")[frame]
        depth = self._frame(src, "depth", frame, padded=True)
        mask = self._frame(src, "instance_mask", frame)
        rgb = self._frame(src, "rgb", frame) if self.colors else None
        pixels = None
        T_cw = rigid_inverse(cam_pose)
        if self.crop is not None:
            meta, grid = crop_tables(src, self.crop, self.workspace_half_extent)

            def kept() -> np.ndarray:  # int32: half the cache memory of the int64 indices
                return crop_pixels(depth, mask, K, cam_pose, src.array("frames/boxes_2d")[frame],
                                   meta, grid, T_cw=T_cw).astype(np.int32)

            # the same pixels for every sample of the frame: cached like the scene's arrays
            pixels = src.derived(("crop pixels", frame, self.crop, self.workspace_half_extent),
                                 kept).astype(np.int64)
        try:
            sample: dict[str, Any] = padded_cloud(
                depth, K, mask, self.num_points, self.rng(index, 0), rgb=rgb,
                max_depth=self.max_depth, normals=self.normals, pixels=pixels)
        except ValueError as exc:
            hint = ("" if self.crop is None else " inside the workspace crop; leave such "
                    "frames out with min_object_points=... or pass crop=None")
            raise ValueError(f"scene {scene} frame {frame}: {exc}{hint}") from None
        sample["K"] = K.astype(np.float32)
        sample["cam_pose"] = cam_pose.astype(np.float32)
        vis = src.array("frames/visible_pixels")[frame]
        visible = np.flatnonzero(vis >= max(1, self.min_visible_pixels)).astype(np.int32) + 1
        sample[_T_CW] = T_cw
        return sample, src, visible, T_cw

    @staticmethod
    def _per_point(sample: dict[str, Any], fn: Any, *args: Any) -> dict[str, np.ndarray]:
        """``fn(*args, points, point_instance, cam_pose)`` -> per-point arrays, computed once
        per distinct pixel when the cloud repeats pixels (fewer candidates than points)."""
        uniq = sample.get(UNIQUE)
        if uniq is None:
            return fn(*args, sample["points"], sample["point_instance"], sample["cam_pose"])
        pts, inst, idx = uniq
        out = fn(*args, pts, inst, sample["cam_pose"])
        return {k: np.take(a, idx, axis=0) for k, a in out.items()}

    def _finish(self, sample: dict[str, Any], index: int, src: SceneArrays | None = None,
                jaws: dict[str | None, str] | None = None) -> dict[str, Any]:
        """Meta and transforms, then the parallel-jaw dense classes of the label dicts in
        ``jaws`` (None = the sample itself, else ``sample["end_effectors"][name]`` -> gripper),
        in the camera frame of the transformed sample."""
        sample.pop(UNIQUE, None)
        T_cw = sample.pop(_T_CW, None)
        sample = super()._finish(sample, index)
        if src is None or self.dense_labels is None or not jaws or not isinstance(sample, dict):
            return sample
        T = T_cw if T_cw is not None else rigid_inverse(sample["cam_pose"])
        if "transform" in sample:
            T = np.asarray(sample["transform"], np.float64) @ T
        for where, name in jaws.items():
            d = sample if where is None else sample.get("end_effectors", {}).get(where)
            if isinstance(d, dict) and "point_grasp_candidate" in d:
                rows = np.asarray(d["point_grasp_candidate"])
                d.update(jaw_classes(src, name, self.dense_labels, rows, T))
        return sample

    def _repr_extra(self) -> list[str]:
        return [f"num_points={self.num_points}, max_depth={self.max_depth}",
                f"crop={self.crop!r}, min_object_points={self.min_object_points}",
                f"dense_labels={self.dense_labels!r}"]
