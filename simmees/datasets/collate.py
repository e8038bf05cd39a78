"""Batching samples whose label arrays are ragged (M grasps, S suctions, K instances per frame).

(The per-instance group of :class:`~simmees.datasets.frames.SimMEESFrames` is called ``objects``
so that its ``objects_batch`` / ``objects_mask`` cannot collide with the ``instance_mask``
image.)

``DataLoader(ds, batch_size=B, collate_fn=collate)`` (default: concatenation) or
``collate_fn=collate_pad`` (padding). Keys are grouped by name:

=========== ============================================== ==========================
group       keys                                            ragged layout
=========== ============================================== ==========================
``grasp``   ``grasp_*``                                     always ragged
``suction`` ``suction_*``                                   always ragged
``objects`` ``boxes_2d``, ``visible_pixels``, ``*_ids``,     always ragged
            ``box3d_*`` (frames)
``point``   ``points``, ``normals``, ``colors``, ``point_*`` stacked (B, N, ...) when every
                                                            sample has the same N, else ragged
=========== ============================================== ==========================

Concatenation: a group's arrays are concatenated along the first axis and ``<group>_batch``
(ΣM,) int64 gives each row's sample number. Padding: arrays become (B, max M, ...) padded with
zeros and ``<group>_mask`` (B, max M) bool marks the real rows. Every other array is stacked to
(B, ...); ``meta`` becomes a list of dicts; nested dicts (``end_effectors``) are collated per
entry the same way. Arrays become torch tensors (uint16 -> int32). Inside a DataLoader worker
the tensors of one batch are views of one shared-memory block (one file descriptor per batch
crosses to the main process instead of one per tensor); the block is freed when the last of
them is.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
import torch.utils.data

__all__ = ["collate", "collate_pad", "key_group"]

_INSTANCE_KEYS = {"boxes_2d", "visible_pixels", "instance_ids", "semantic_ids", "object_ids",
                  "box3d_center", "box3d_extents", "box3d_rotation"}
_POINT_KEYS = {"points", "normals", "colors"}


def key_group(key: str) -> str | None:
    """The ragged group of ``key`` (``grasp``, ``suction``, ``objects``, ``point``) or None."""
    if key.startswith("grasp_"):
        return "grasp"
    if key.startswith("suction_"):
        return "suction"
    if key in _INSTANCE_KEYS:
        return "objects"
    if key in _POINT_KEYS or key.startswith("point_"):
        return "point"
    return None


def _np(a: Any) -> np.ndarray:
    arr = a.numpy() if isinstance(a, torch.Tensor) else np.asarray(a)
    return arr.astype(np.int32) if arr.dtype == np.uint16 else arr


_ALIGN = 64  # bytes between the arrays of a batch block (aligned for any dtype and SIMD)
_TORCH_DTYPES: dict[np.dtype, torch.dtype] = {}


def _torch_dtype(dtype: np.dtype) -> torch.dtype:
    t = _TORCH_DTYPES.get(dtype)
    if t is None:  # raises TypeError for the dtypes torch.from_numpy does not take
        t = _TORCH_DTYPES[dtype] = torch.from_numpy(np.empty(0, dtype)).dtype
    return t


def _shared_block(nbytes: int) -> torch.UntypedStorage | None:
    """``nbytes`` of shared memory (torch's own allocator for it, as its default collate uses);
    None where this torch lacks it (then each tensor is shared on its own when pickled)."""
    new_shared = getattr(torch.UntypedStorage, "_new_shared", None)
    return None if new_shared is None else new_shared(nbytes)


class _Outputs:
    """The arrays of one batch: planned first (where it goes, shape, dtype, how to fill it),
    then allocated and filled. Inside a DataLoader worker they share one block of shared memory
    (what torch's default collate does per array), so a batch crosses to the main process as a
    single file descriptor instead of one per tensor, and without the copy into shared memory
    that pickling a tensor makes; elsewhere each array is allocated on its own."""

    def __init__(self) -> None:
        self.jobs: list[tuple[dict[str, Any], str, tuple[int, ...], np.dtype,
                              Callable[[np.ndarray], Any]]] = []

    def add(self, out: dict[str, Any], key: str, shape: tuple[int, ...], dtype: Any,
            fill: Callable[[np.ndarray], Any]) -> None:
        out[key] = None  # its place in the key order; the tensor comes in finish()
        self.jobs.append((out, key, tuple(int(n) for n in shape), np.dtype(dtype), fill))

    def stack(self, out: dict[str, Any], key: str, arrays: list[Any]) -> None:
        # numpy, not torch.stack: torch's intra-op threads make it 10-100x slower on busy CPUs
        parts = [_np(a) for a in arrays]
        self.add(out, key, (len(parts), *parts[0].shape), np.result_type(*parts),
                 lambda dst: np.stack(parts, out=dst))

    def cat(self, out: dict[str, Any], key: str, arrays: list[Any]) -> None:
        parts = [_np(a) for a in arrays]
        rows = sum(len(p) for p in parts)
        self.add(out, key, (rows, *parts[0].shape[1:]), np.result_type(*parts),
                 lambda dst: np.concatenate(parts, out=dst))

    def array(self, out: dict[str, Any], key: str, value: np.ndarray) -> None:
        self.add(out, key, value.shape, value.dtype, lambda dst: np.copyto(dst, value))

    def finish(self) -> None:
        shared = torch.utils.data.get_worker_info() is not None
        offsets, total = [], 0
        for _, _, shape, dtype, _ in self.jobs:
            _torch_dtype(dtype)
            offsets.append(total)
            total += -(-int(np.prod(shape, dtype=np.int64)) * dtype.itemsize // _ALIGN) * _ALIGN
        storage = _shared_block(total) if shared and total else None
        for (out, key, shape, dtype, fill), offset in zip(self.jobs, offsets, strict=True):
            if storage is None or 0 in shape:  # (empty: numpy's strides, nothing to share)
                dst = np.empty(shape, dtype)
                fill(dst)
                out[key] = torch.from_numpy(dst)
            else:
                t = torch.empty(0, dtype=_torch_dtype(dtype))
                t.set_(storage, offset // dtype.itemsize, shape,
                       torch.empty(shape, dtype=torch.int8, device="meta").stride())
                fill(t.numpy())
                out[key] = t


def _collate(batch: Sequence[dict[str, Any]], pad: bool, outs: _Outputs) -> dict[str, Any]:
    keys = list(batch[0])
    for s in batch[1:]:
        if list(s) != keys:
            raise ValueError(f"samples have different keys: {keys} vs {list(s)}")
    out: dict[str, Any] = {}
    groups: dict[str, list[str]] = {}
    for key in keys:
        first = batch[0][key]
        if key == "meta":
            out[key] = [s[key] for s in batch]
        elif isinstance(first, dict):
            out[key] = {name: _collate([s[key][name] for s in batch], pad, outs)
                        for name in first}
        elif isinstance(first, np.ndarray | torch.Tensor) and key_group(key):
            groups.setdefault(key_group(key), []).append(key)
        elif isinstance(first, np.ndarray | torch.Tensor):
            shapes = {tuple(np.shape(s[key])) for s in batch}
            if len(shapes) > 1:
                raise ValueError(f"key {key!r} has different shapes in one batch: {shapes}")
            outs.stack(out, key, [s[key] for s in batch])
        else:
            out[key] = [s[key] for s in batch]
    for group, gkeys in groups.items():
        lengths = [len(s[gkeys[0]]) for s in batch]
        for k in gkeys:
            if [len(s[k]) for s in batch] != lengths:
                raise ValueError(f"{k!r} does not have the length of {gkeys[0]!r} in a sample")
        if group == "point" and len(set(lengths)) == 1:
            for k in gkeys:
                outs.stack(out, k, [s[k] for s in batch])
            continue
        if pad:
            width = max(lengths) if lengths else 0
            for k in gkeys:
                parts = [_np(s[k]) for s in batch]

                def fill(dst: np.ndarray, parts: list[np.ndarray] = parts) -> None:
                    dst[...] = 0
                    for b, t in enumerate(parts):
                        dst[b, : len(t)] = t

                outs.add(out, k, (len(batch), width, *parts[0].shape[1:]), parts[0].dtype, fill)
            outs.array(out, f"{group}_mask",
                       np.arange(width)[None, :] < np.asarray(lengths)[:, None])
        else:
            for k in gkeys:
                outs.cat(out, k, [s[k] for s in batch])
            outs.array(out, f"{group}_batch",
                       np.repeat(np.arange(len(batch), dtype=np.int64), lengths))
    return out


def _collate_batch(batch: Sequence[dict[str, Any]], pad: bool) -> dict[str, Any]:
    if not batch:
        raise ValueError("cannot collate an empty batch")
    outs = _Outputs()
    out = _collate(batch, pad, outs)
    outs.finish()
    return out


def collate(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Concatenate ragged groups and add ``<group>_batch`` indices (module docstring)."""
    return _collate_batch(batch, pad=False)


def collate_pad(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Pad ragged groups to the longest sample and add ``<group>_mask`` (module docstring)."""
    return _collate_batch(batch, pad=True)
