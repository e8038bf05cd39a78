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
entry the same way. Arrays become torch tensors (uint16 -> int32).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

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


def _stack(arrays: list[Any]) -> torch.Tensor:
    # numpy, not torch.stack: torch's intra-op threads make it 10-100x slower on busy CPUs
    return torch.from_numpy(np.stack([_np(a) for a in arrays]))


def _cat(arrays: list[Any]) -> torch.Tensor:
    return torch.from_numpy(np.concatenate([_np(a) for a in arrays]))


def _collate(batch: Sequence[dict[str, Any]], pad: bool) -> dict[str, Any]:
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
            out[key] = {name: _collate([s[key][name] for s in batch], pad) for name in first}
        elif isinstance(first, np.ndarray | torch.Tensor) and key_group(key):
            groups.setdefault(key_group(key), []).append(key)
        elif isinstance(first, np.ndarray | torch.Tensor):
            shapes = {tuple(np.shape(s[key])) for s in batch}
            if len(shapes) > 1:
                raise ValueError(f"key {key!r} has different shapes in one batch: {shapes}")
            out[key] = _stack([s[key] for s in batch])
        else:
            out[key] = [s[key] for s in batch]
    for group, gkeys in groups.items():
        lengths = [len(s[gkeys[0]]) for s in batch]
        for k in gkeys:
            if [len(s[k]) for s in batch] != lengths:
                raise ValueError(f"{k!r} does not have the length of {gkeys[0]!r} in a sample")
        if group == "point" and len(set(lengths)) == 1:
            for k in gkeys:
                out[k] = _stack([s[k] for s in batch])
            continue
        if pad:
            width = max(lengths) if lengths else 0
            mask = torch.from_numpy(np.arange(width)[None, :] < np.asarray(lengths)[:, None])
            for k in gkeys:
                parts = [_np(s[k]) for s in batch]
                padded = np.zeros((len(batch), width, *parts[0].shape[1:]), parts[0].dtype)
                for b, t in enumerate(parts):
                    padded[b, : len(t)] = t
                out[k] = torch.from_numpy(padded)
            out[f"{group}_mask"] = mask
        else:
            for k in gkeys:
                out[k] = _cat([s[k] for s in batch])
            out[f"{group}_batch"] = torch.from_numpy(
                np.repeat(np.arange(len(batch), dtype=np.int64), lengths))
    return out


def collate(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Concatenate ragged groups and add ``<group>_batch`` indices (module docstring)."""
    if not batch:
        raise ValueError("cannot collate an empty batch")
    return _collate(batch, pad=False)


def collate_pad(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Pad ragged groups to the longest sample and add ``<group>_mask`` (module docstring)."""
    if not batch:
        raise ValueError("cannot collate an empty batch")
    return _collate(batch, pad=True)
