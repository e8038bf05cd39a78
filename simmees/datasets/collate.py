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
crosses to the main process instead of one per tensor), taken from the worker's pool of
``memfd`` blocks (Linux) and written again only once the worker's views and the main process's
batch are gone (:class:`_PoolBlock`: fresh shared memory costs a page fault per 4 KiB on first
write, more than the copy); without ``os.memfd_create``, from torch's shared-memory allocator
per batch.
"""

from __future__ import annotations

import math
import mmap
import multiprocessing.reduction
import os
import struct
import weakref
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


_UINT16 = np.dtype(np.uint16)


def _np(a: Any) -> np.ndarray:
    if type(a) is np.ndarray and a.dtype != _UINT16:  # the common case, without the calls
        return a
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
    None where this torch lacks it (then each tensor is shared on its own when pickled). The
    fallback of :class:`_BlockPool` where ``os.memfd_create`` is missing (not Linux)."""
    new_shared = getattr(torch.UntypedStorage, "_new_shared", None)
    return None if new_shared is None else new_shared(nbytes)


#: bytes at the start of a pooled block: int64 batches sent (written by the worker only),
#: int64 batches released (written by the main process only); the arrays follow
_HEADER = 64
#: pooled blocks a worker keeps (beyond it, blocks are closed once the main process is done)
MAX_POOLED = 8


class _PoolBlock:
    """A shared-memory file (``memfd``) mapped in a worker and reused from batch to batch.

    Fresh shared memory costs the kernel a zeroed page and a page fault per 4 KiB on first
    write (~1.2 ms per MB on the benchmark machine against ~0.1 ms to overwrite pages already
    mapped), so a worker writes each batch into a block the main process is done with. The
    block is free when no worker-side view of it is alive (``views``) and the main process has
    released every batch sent in it (header counters equal)."""

    def __init__(self, nbytes: int) -> None:
        self.nbytes = int(nbytes)
        self.fd = os.memfd_create("simmees-batch", os.MFD_CLOEXEC)
        try:
            os.ftruncate(self.fd, self.nbytes)
            self.map = mmap.mmap(self.fd, self.nbytes)
        except BaseException:
            os.close(self.fd)
            raise
        self.views = 0

    def free(self) -> bool:
        sent, released = struct.unpack_from("qq", self.map, 0)
        return self.views == 0 and sent == released

    def view(self) -> np.ndarray:
        """The block as a uint8 array for one batch (its tensors are views of it: numpy views,
        cheaper to make than torch's); the block counts as used by the worker until the last
        of them is gone."""
        arr = np.frombuffer(self.map, np.uint8)  # a new array per batch: the tensors hold it
        self.views += 1
        weakref.finalize(arr, self._view_done).atexit = False
        return arr

    def _view_done(self) -> None:
        self.views -= 1

    def mark_sent(self) -> None:
        (sent,) = struct.unpack_from("q", self.map, 0)
        struct.pack_into("q", self.map, 0, sent + 1)

    def close(self) -> None:
        self.map.close()
        os.close(self.fd)


class _BlockPool:
    """The reusable batch blocks of one worker process (:class:`_PoolBlock`)."""

    def __init__(self) -> None:
        self.pid = os.getpid()
        self.blocks: list[_PoolBlock] = []

    def take(self, nbytes: int) -> _PoolBlock:
        """A free block of at least ``nbytes`` (the smallest one), or a new one (12.5 % and a
        page of slack, so batches of slightly different sizes reuse it). Free blocks too small
        for this batch, more than 4 times its size, or beyond :data:`MAX_POOLED` blocks are
        closed (so one large batch does not keep its memory for good)."""
        free = [b for b in self.blocks if b.free()]
        fits = [b for b in free if nbytes <= b.nbytes <= 4 * nbytes + (1 << 20)]
        for b in free:
            if b.nbytes < nbytes or b.nbytes > 4 * nbytes + (1 << 20):
                self._close(b)
        if fits:
            return min(fits, key=lambda b: b.nbytes)
        block = _PoolBlock(-(-(nbytes + nbytes // 8 + 4096) // 4096) * 4096)
        self.blocks.append(block)
        while len(self.blocks) > MAX_POOLED:
            idle = [b for b in self.blocks if b.free() and b is not block]
            if not idle:
                break
            self._close(idle[0])
        return block

    def _close(self, block: _PoolBlock) -> None:
        self.blocks.remove(block)
        block.close()


_POOL: _BlockPool | None = None


def _pool() -> _BlockPool | None:
    """This process's block pool (a new one after a fork); None without ``os.memfd_create``."""
    global _POOL
    if not hasattr(os, "memfd_create"):
        return None
    if _POOL is None or _POOL.pid != os.getpid():
        _POOL = _BlockPool()
    return _POOL


class _Ref:
    """Where one tensor of a pooled batch lies in its block (pickled instead of the tensor)."""

    __slots__ = ("offset", "shape", "stride", "dtype")

    def __init__(self, offset: int, shape: tuple[int, ...], stride: tuple[int, ...],
                 dtype: np.dtype) -> None:
        self.offset, self.shape, self.stride, self.dtype = offset, shape, stride, dtype

    def __reduce__(self) -> tuple[Any, ...]:
        return _Ref, (self.offset, self.shape, self.stride, self.dtype)


def _extent(shape: tuple[int, ...], stride: tuple[int, ...]) -> int:
    """Elements spanned by a (non-empty) strided array."""
    return 1 + sum((n - 1) * s for n, s in zip(shape, stride, strict=True))


def _view_at(block: np.ndarray, offset: int, shape: tuple[int, ...],
             dtype: np.dtype) -> torch.Tensor:
    """A C-contiguous (``shape``, ``dtype``) tensor over ``block[offset:]`` (uint8 array)."""
    end = offset + math.prod(shape) * dtype.itemsize
    return torch.from_numpy(block[offset:end].view(dtype).reshape(shape))


def _contiguous_strides(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Element strides of a C-contiguous tensor of ``shape`` (torch's rule)."""
    out, step = [], 1
    for n in reversed(shape):
        out.append(step)
        step *= max(n, 1)
    return tuple(reversed(out))


def _tensor_at(block: np.ndarray, ref: _Ref) -> torch.Tensor:
    """The tensor ``ref`` describes, a view of the uint8 array ``block``."""
    if ref.stride == _contiguous_strides(ref.shape):
        return _view_at(block, ref.offset, ref.shape, ref.dtype)
    end = ref.offset + _extent(ref.shape, ref.stride) * ref.dtype.itemsize
    flat = torch.from_numpy(block[ref.offset:end].view(ref.dtype))
    return flat.as_strided(ref.shape, ref.stride)


def _skeleton(value: Any, base: int, nbytes: int) -> Any:
    """``value`` with every tensor lying in the block at address ``base`` replaced by its
    :class:`_Ref` (dicts and lists are walked; anything else is pickled as it is)."""
    if isinstance(value, dict):
        return {k: _skeleton(v, base, nbytes) for k, v in value.items()}
    if isinstance(value, list):
        return [_skeleton(v, base, nbytes) for v in value]
    if isinstance(value, torch.Tensor) and value.device.type == "cpu" and value.numel():
        try:
            dtype = _numpy_dtype(value.dtype)
        except TypeError:  # no numpy equivalent (bfloat16): torch pickles it
            return value
        start = value.data_ptr() - base
        end = start + _extent(tuple(value.shape), value.stride()) * dtype.itemsize
        if _HEADER <= start and end <= nbytes and min(value.stride()) >= 0:
            return _Ref(start, tuple(value.shape), tuple(value.stride()), dtype)
    return value


_NUMPY_DTYPES: dict[torch.dtype, np.dtype] = {}


def _numpy_dtype(dtype: torch.dtype) -> np.dtype:
    d = _NUMPY_DTYPES.get(dtype)
    if d is None:  # raises TypeError for the dtypes numpy does not have
        d = _NUMPY_DTYPES[dtype] = torch.empty(0, dtype=dtype).numpy().dtype
    return d


def _rebuild(fd: Any, nbytes: int, skeleton: dict[str, Any]) -> dict[str, Any]:
    """The main process's side of a pooled batch: map the block (the worker's file, its
    descriptor passed over a socket), make the tensors views of it, and count the batch
    released once the last of them is gone (then the worker may reuse the block)."""
    handle = fd.detach()
    try:
        block = mmap.mmap(handle, nbytes)
    finally:
        os.close(handle)
    arr = np.frombuffer(block, np.uint8)  # the tensors hold it; gone with the last of them
    weakref.finalize(arr, _release, block).atexit = False
    return _fill(skeleton, arr)


def _fill(value: Any, whole: np.ndarray) -> Any:
    """``value`` with each :class:`_Ref` replaced by its view of ``whole`` (a module-level
    function, not a closure: a recursive closure is a reference cycle, which would keep the
    block mapped, and the worker from reusing it, until the garbage collector runs)."""
    if isinstance(value, dict):
        return {k: _fill(v, whole) for k, v in value.items()}
    if isinstance(value, list):
        return [_fill(v, whole) for v in value]
    return _tensor_at(whole, value) if isinstance(value, _Ref) else value


def _release(block: mmap.mmap) -> None:
    (released,) = struct.unpack_from("q", block, 8)
    struct.pack_into("q", block, 8, released + 1)


class _PooledBatch(dict):
    """A batch made in a worker whose tensors are views of one :class:`_PoolBlock`; pickled
    (to the main process) as the block's file descriptor and where each tensor lies in it,
    and unpickled as a plain dict (:func:`_rebuild`)."""

    def __reduce__(self) -> tuple[Any, ...]:
        block: _PoolBlock = self._block  # type: ignore[attr-defined]
        skeleton = _skeleton(dict(self), self._base, block.nbytes)  # type: ignore[attr-defined]
        block.mark_sent()
        return _rebuild, (multiprocessing.reduction.DupFd(block.fd), block.nbytes, skeleton)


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

    def finish(self) -> tuple[_PoolBlock, int] | None:
        """Allocate and fill; inside a worker, returns the pooled block the arrays are views
        of and its address (None elsewhere, or with torch's allocator as the fallback)."""
        shared = torch.utils.data.get_worker_info() is not None
        offsets, total = [], 0
        for _, _, shape, dtype, _ in self.jobs:
            _torch_dtype(dtype)
            offsets.append(total)
            total += -(-math.prod(shape) * dtype.itemsize // _ALIGN) * _ALIGN
        pool = _pool() if shared and total else None
        if pool is not None:
            block = pool.take(_HEADER + total)
            whole = block.view()
            for (out, key, shape, dtype, fill), offset in zip(self.jobs, offsets, strict=True):
                t = (torch.from_numpy(np.empty(shape, dtype)) if 0 in shape else
                     _view_at(whole, _HEADER + offset, shape, dtype))
                fill(t.numpy())
                out[key] = t
            return block, whole.ctypes.data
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
        return None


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
    pooled = outs.finish()
    if pooled is None:
        return out
    shared = _PooledBatch(out)
    shared._block, shared._base = pooled
    return shared


def collate(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Concatenate ragged groups and add ``<group>_batch`` indices (module docstring)."""
    return _collate_batch(batch, pad=False)


def collate_pad(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Pad ragged groups to the longest sample and add ``<group>_mask`` (module docstring)."""
    return _collate_batch(batch, pad=True)
