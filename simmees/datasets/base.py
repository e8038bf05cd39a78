"""The base of every simmees torch Dataset: root validation, splits, a frame index, lazy HDF5.

One sample = one frame of one scene. A dataset object holds only the root path, the split name
and two small index arrays (scene id and frame number per sample); HDF5 files are opened on first
use in the process that reads them (each DataLoader worker opens its own handles, at most
``max_open_files`` at a time), never in ``__init__``, and handles are dropped when the object is
pickled or forked. Per-scene arrays that every frame of a scene shares (intrinsics, camera poses,
visible pixel counts, grasp candidates and verdicts) are read once per process and kept in a
least-recently-used :class:`ArrayCache` of at most ``cache_bytes``. Per-sample randomness comes
from :meth:`SceneFrameDataset.rng`, seeded from ``(seed, epoch, index)``, so a sample does not
depend on which worker produced it.
"""

from __future__ import annotations

import functools
import logging
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch.utils.data
from h5py import h5s

from simmees.datasets.format import scene_filename
from simmees.datasets.manifest import read_manifest
from simmees.datasets.transforms_api import call_transform

__all__ = ["ArrayCache", "CachedFile", "DatasetNotFoundError", "SceneArrays", "SceneFileError",
           "SceneFrameDataset", "SceneSource", "GENERATE_HINT", "valid_split_names"]

log = logging.getLogger(__name__)

#: bytes an :class:`ArrayCache` entry counts for on top of its data
ENTRY_OVERHEAD = 128

GENERATE_HINT = ("generate one with `simmees generate --preset demo --out {root}` (rerunning the "
                 "same command resumes an interrupted run and skips complete scenes)")


class DatasetNotFoundError(FileNotFoundError):
    """The root is not a (complete) simmees dataset; the message says what is missing."""


class SceneFileError(OSError):
    """A scene file that cannot be read (truncated, corrupted, fewer frames than the manifest
    says); the message names the file, the sample and the fix."""


#: what h5py and the readers raise for a truncated, corrupted or incomplete file
_READ_ERRORS = (OSError, KeyError, IndexError)
#: marks an exception raised by the user's transforms (not the file's fault)
_FROM_TRANSFORMS = "_simmees_from_transforms"


def _naming_the_file(getitem: Callable[..., Any]) -> Callable[..., Any]:
    """Wrap a dataset's ``__getitem__`` so a read error becomes one :class:`SceneFileError`
    naming the scene file (an out-of-range index stays an ``IndexError``)."""

    @functools.wraps(getitem)
    def wrapper(self: SceneFrameDataset, index: int) -> Any:
        scene, frame = self.locate(index)  # IndexError for a bad index, as a sequence raises
        try:
            return getitem(self, index)
        except SceneFileError:
            raise
        except _READ_ERRORS as exc:
            if getattr(exc, _FROM_TRANSFORMS, False):
                raise
            path = self.root / "scenes" / scene_filename(scene)
            raise SceneFileError(
                f"{path}: cannot read frame {frame} (sample {int(index)}): "
                f"{type(exc).__name__}: {exc}; check the folder with `simmees verify "
                f"{self.root}`, delete the file and rerun the generate command to rewrite it"
            ) from exc

    return wrapper


def valid_split_names(root: str | Path) -> list[str]:
    """Names of the split files present under ``root/splits/``."""
    return sorted(p.stem for p in (Path(root) / "splits").glob("*.txt"))


class CachedFile:
    """An open scene file whose dataset handles and group listings are looked up once (h5py's
    path lookup costs more than reading a small dataset)."""

    def __init__(self, path: Path) -> None:
        self.file = h5py.File(path, "r")
        self._ds: dict[str, h5py.Dataset] = {}
        self._keys: dict[str, list[str]] = {}
        self._shapes: dict[str, tuple[int, tuple[int, ...]]] = {}
        self._spaces = threading.local()

    def dataset(self, path: str) -> h5py.Dataset:
        ds = self._ds.get(path)
        if ds is None:
            ds = self._ds[path] = self.file[path]
        return ds

    def read(self, path: str, index: Any = ()) -> np.ndarray:
        """``file[path][index]`` as an array (``index=()`` reads all)."""
        return np.asarray(self.dataset(path)[index])

    def array(self, path: str) -> np.ndarray:
        """The whole dataset ``path`` (what :meth:`SceneArrays.array` caches)."""
        return self.read(path)

    def read_frame(self, path: str, frame: int, out: np.ndarray | None = None,
                   at: tuple[int, ...] | None = None) -> np.ndarray:
        """Frame ``frame`` of the (F, ...) dataset ``path``, read by HDF5 straight into ``out``
        (default: a new array of the frame's shape), at offset ``at`` of ``out`` (e.g. inside
        a padded buffer); returns ``out``. The same values as ``file[path][frame]``, without
        h5py's selection parsing."""
        ds = self.dataset(path)
        n, shape = self._shape(path, ds)
        if not 0 <= frame < n:
            raise IndexError(f"frame {frame} out of range for {path!r} with {n} frames")
        if not shape or 0 in shape:  # nothing for the low-level path to win
            arr = np.asarray(ds[frame])
            if out is None:
                return arr
            start = tuple(at) if at is not None else (0,) * out.ndim
            out[tuple(slice(s, s + d) for s, d in zip(start, arr.shape, strict=True))] = arr
            return out
        if out is None:
            out = np.empty(shape, ds.dtype)
        if not out.flags.c_contiguous or out.dtype != ds.dtype:
            raise ValueError("out must be a C-contiguous array of the dataset's dtype")
        # the file and memory spaces, made once per thread, path and buffer layout (making
        # them costs about as much as decompressing a mask)
        spaces = self._spaces.__dict__
        key = (path, out.shape, None if at is None else tuple(at))
        pair = spaces.get(key)
        if pair is None:
            mspace = h5s.create_simple(out.shape)
            if at is not None or out.shape != shape:
                start = tuple(at) if at is not None else (0,) * out.ndim
                mspace.select_hyperslab(start, shape)
            pair = spaces[key] = (ds.id.get_space(), mspace)
        fspace, mspace = pair
        fspace.select_hyperslab((frame,) + (0,) * len(shape), (1, *shape))
        ds.id.read(mspace, fspace, out)
        return out

    def _shape(self, path: str, ds: h5py.Dataset) -> tuple[int, tuple[int, ...]]:
        """(frames, frame shape) of the (F, ...) dataset ``path``."""
        got = self._shapes.get(path)
        if got is None:
            got = self._shapes[path] = (int(ds.shape[0]), tuple(ds.shape[1:]))
        return got

    def keys(self, path: str) -> list[str]:
        """Sorted member names of group ``path``."""
        k = self._keys.get(path)
        if k is None:
            k = self._keys[path] = sorted(self.file[path].keys())
        return k

    def close(self) -> None:
        self._ds.clear()
        self._spaces = threading.local()
        self.file.close()


class ArrayCache:
    """Arrays by key, least recently used dropped first once they hold more than ``max_bytes``
    in total (an array larger than that is returned but not kept). Cached arrays are read-only:
    callers copy what they hand out. One per dataset object and process, so its memory is
    bounded per DataLoader worker and does not grow with epochs."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = int(max_bytes)
        self._arrays: OrderedDict[Hashable, np.ndarray] = OrderedDict()
        self.nbytes = 0
        self.hits = 0
        self.misses = 0

    def get(self, key: Hashable, load: Callable[[], np.ndarray]) -> np.ndarray:
        arr = self._arrays.get(key)
        if arr is not None:
            self._arrays.move_to_end(key)
            self.hits += 1
            return arr
        self.misses += 1
        arr = np.asarray(load())
        arr.flags.writeable = False
        size = self.size(arr)
        if size <= self.max_bytes:
            self._arrays[key] = arr
            self.nbytes += size
            while self.nbytes > self.max_bytes:
                _, old = self._arrays.popitem(last=False)
                self.nbytes -= self.size(old)
        return arr

    @staticmethod
    def size(arr: np.ndarray) -> int:
        """Bytes an entry counts for: its data plus a fixed overhead (so empty arrays count)."""
        return int(arr.nbytes) + ENTRY_OVERHEAD

    def clear(self) -> None:
        self._arrays.clear()
        self.nbytes = 0

    def __len__(self) -> int:
        return len(self._arrays)

    def __repr__(self) -> str:
        return (f"ArrayCache({len(self)} arrays, {self.nbytes} of {self.max_bytes} bytes, "
                f"{self.hits} hits, {self.misses} misses)")


class SceneArrays:
    """One scene's file with whole-array reads served from the dataset's :class:`ArrayCache`
    (``array``), group listings (``keys``) and frame reads (``read_frame``)."""

    def __init__(self, file: CachedFile, cache: ArrayCache, scene_id: int) -> None:
        self.file = file
        self.cache = cache
        self.scene_id = int(scene_id)

    def array(self, path: str) -> np.ndarray:
        """The whole dataset ``path``, read-only (copy before modifying or handing out)."""
        return self.cache.get((self.scene_id, path), lambda: self.file.read(path))

    def keys(self, path: str) -> list[str]:
        return self.file.keys(path)

    def read_frame(self, path: str, frame: int, out: np.ndarray | None = None,
                   at: tuple[int, ...] | None = None) -> np.ndarray:
        return self.file.read_frame(path, frame, out, at)

    def derived(self, name: Hashable, compute: Callable[[], np.ndarray]) -> np.ndarray:
        """An array computed from this scene's data (e.g. the crop's ground grid, the dense
        labels' tables), cached like :meth:`array` under ``name``; read-only."""
        return self.cache.get((self.scene_id, "derived", name), compute)


#: what the label readers take: an open file, or one with cached whole-array reads
SceneSource = CachedFile | SceneArrays


class SceneFrameDataset(torch.utils.data.Dataset):
    """Frames of the scenes of one split of a dataset folder (docs/format.md); a
    ``torch.utils.data.Dataset`` (so ``ds_a + ds_b`` is a ``ConcatDataset``).

    Args:
        root: dataset folder written by ``simmees generate`` (``manifest.json``, ``splits/``,
            ``scenes/``); ``~`` is expanded.
        split: name of a file ``root/splits/<split>.txt`` (``train``, ``val``, ``test_seen``,
            ``test_similar``, ``test_novel`` after ``simmees splits``; ``train``/``val``/``test``
            for datasets as generated).
        transforms: callable ``t(sample) -> sample`` (torchvision style) or
            ``t(sample, rng) -> sample`` (see :mod:`simmees.datasets.transforms`) applied last;
            ``rng`` is a ``numpy.random.Generator`` seeded from (seed, epoch, index).
        seed: seed of the per-sample randomness (resampling, transforms).
        skip_incomplete: drop scenes of the split that are not complete (with a warning) instead
            of raising :class:`DatasetNotFoundError`.
        max_open_files: HDF5 handles kept open per process (least recently used are closed).
        cache_bytes: bytes of per-scene arrays (camera, visibility, candidates, verdicts, the
            tables derived from them) and per-frame crop pixels kept per process
            (:class:`ArrayCache`; 0 reads / computes them for every sample).
    """

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "__getitem__" in cls.__dict__:
            cls.__getitem__ = _naming_the_file(cls.__dict__["__getitem__"])

    def __init__(
        self, root: str | Path, split: str = "train", transforms: Any = None, seed: int = 0,
        skip_incomplete: bool = False, max_open_files: int = 64, cache_bytes: int = 32 << 20,
    ) -> None:
        self.root = Path(root).expanduser()
        self.split = str(split)
        self.transforms = transforms
        self.seed = int(seed)
        self.epoch = 0
        self.max_open_files = int(max_open_files)
        manifest = self._read_manifest()
        self.generation_seed = int(manifest.get("seed", 0))
        #: the generation config of the dataset (``manifest.json``'s ``config``)
        self.config: dict[str, Any] = dict(manifest.get("config", {}))
        self.available_end_effectors: tuple[str, ...] = tuple(manifest.get("end_effectors", []))
        #: user end effectors of the dataset (name -> spec dict, docs/end_effectors.md)
        self.end_effector_specs: dict[str, dict[str, Any]] = dict(
            manifest.get("config", {}).get("end_effector_specs") or {})
        scene_ids = self._read_split()
        self.scene_ids = self._check_scenes(manifest, scene_ids, skip_incomplete)
        counts = [int(manifest["scenes"][str(s)].get("num_frames", 0)) for s in self.scene_ids]
        self._scene_of = np.repeat(np.asarray(self.scene_ids, np.int32), counts).astype(np.int32)
        self._frame_of = (np.concatenate([np.arange(c, dtype=np.int32) for c in counts])
                          if counts else np.zeros(0, np.int32))
        self._files: OrderedDict[int, CachedFile] = OrderedDict()
        self.cache_bytes = int(cache_bytes)
        self._cache = ArrayCache(self.cache_bytes)
        self._local = threading.local()
        self._pid = os.getpid()
        if not len(self):
            log.warning("split %r of %s has no frames (%d scenes listed in splits/%s.txt); "
                        "a DataLoader over it yields nothing", self.split, self.root,
                        len(scene_ids), self.split)

    def user_end_effectors(self, kind: str) -> tuple[str, ...]:
        """Names of the dataset's user end effectors of ``kind`` (``parallel_jaw`` /
        ``suction``)."""
        return tuple(n for n, s in self.end_effector_specs.items() if s.get("kind") == kind)

    # ----------------------------------------------------------------- validation
    def _read_manifest(self) -> dict[str, Any]:
        hint = GENERATE_HINT.format(root=self.root)
        if not self.root.is_dir():
            raise DatasetNotFoundError(f"dataset root {self.root} does not exist; {hint}")
        try:
            return read_manifest(self.root)
        except FileNotFoundError:
            raise DatasetNotFoundError(
                f"{self.root} has no manifest.json, so it is not a simmees dataset; {hint}"
            ) from None

    def _read_split(self) -> list[int]:
        valid = valid_split_names(self.root)
        path = self.root / "splits" / f"{self.split}.txt"
        if not path.exists():
            extra = ""
            if self.split.startswith("test_") or not valid:
                extra = (f"; write the train/val/test_seen/test_similar/test_novel files with "
                         f"`simmees splits {self.root}`")
            raise ValueError(f"unknown split {self.split!r} for {self.root}; valid splits: "
                             f"{', '.join(valid) or 'none'}{extra}")
        return [int(x) for x in path.read_text().split()]

    def _check_scenes(self, manifest: dict[str, Any], ids: list[int], skip: bool) -> list[int]:
        scenes = manifest.get("scenes", {})
        bad: list[str] = []
        good: list[int] = []
        for sid in ids:
            entry = scenes.get(str(sid), {})
            path = self.root / "scenes" / scene_filename(sid)
            if entry.get("status") != "complete":
                bad.append(f"{sid} ({entry.get('status', 'not in manifest')})")
            elif not path.exists():
                bad.append(f"{sid} (file {path.name} missing)")
            else:
                good.append(sid)
        if bad:
            msg = (f"split {self.split!r} of {self.root}: {len(bad)} of {len(ids)} scenes are not "
                   f"complete: {', '.join(bad[:10])}{' ...' if len(bad) > 10 else ''}; finish "
                   f"them by rerunning the `simmees generate ... --out {self.root}` command that "
                   "made the dataset (it resumes), or pass skip_incomplete=True")
            if not skip:
                raise DatasetNotFoundError(msg)
            log.warning("%s; skipping them", msg.split("; finish")[0])
        return good

    # ----------------------------------------------------------------- index / files
    def __len__(self) -> int:
        return int(len(self._scene_of))

    def _check_index(self, index: int) -> int:
        n = len(self)
        i = int(index)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"index {index} out of range for {n} samples")
        return i

    def locate(self, index: int) -> tuple[int, int]:
        """(scene id, frame number) of sample ``index``."""
        i = self._check_index(index)
        return int(self._scene_of[i]), int(self._frame_of[i])

    def _file(self, scene_id: int) -> CachedFile:
        if os.getpid() != self._pid:  # forked: the parent's handles are not ours to use
            self._files = OrderedDict()
            self._pid = os.getpid()
        f = self._files.get(scene_id)
        if f is None:
            f = CachedFile(self.root / "scenes" / scene_filename(scene_id))
            self._files[scene_id] = f
            while len(self._files) > self.max_open_files:
                _, old = self._files.popitem(last=False)
                old.close()
        else:
            self._files.move_to_end(scene_id)
        return f

    def _buffer(self, name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        """A scratch array of this thread, reused from sample to sample (one per ``name``;
        a new one when the shape or dtype changes). Allocating the frame-sized arrays afresh
        for every sample costs page faults; nothing a sample holds may be a buffer."""
        bufs = self._local.__dict__.setdefault("buffers", {})
        buf = bufs.get(name)
        if buf is None or buf.shape != tuple(shape) or buf.dtype != dtype:
            buf = bufs[name] = np.empty(shape, dtype)
        return buf

    def _scene(self, scene_id: int) -> SceneArrays:
        """The scene's open file with cached whole-array reads."""
        return SceneArrays(self._file(scene_id), self._cache, scene_id)

    def close(self) -> None:
        """Close this process's HDF5 handles (they reopen on the next access) and empty its
        array cache."""
        for f in self._files.values():
            f.close()
        self._files = OrderedDict()
        self._cache.clear()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_files"] = OrderedDict()
        state["_cache"] = ArrayCache(self.cache_bytes)
        del state["_local"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._local = threading.local()
        self._pid = os.getpid()

    # ----------------------------------------------------------------- randomness / meta
    def set_epoch(self, epoch: int) -> None:
        """Change the per-sample randomness of the next pass (call before iterating a
        DataLoader; with ``persistent_workers=True`` the workers keep the epoch they started
        with)."""
        self.epoch = int(epoch)

    def rng(self, index: int, stream: int = 0) -> np.random.Generator:
        """The generator of sample ``index`` for this (seed, epoch); ``stream`` separates uses
        (0 = resampling, 1 = transforms)."""
        return np.random.default_rng([self.seed, self.epoch, int(index), int(stream)])

    @property
    def end_effector(self) -> str:
        return ""

    def meta(self, index: int) -> dict[str, Any]:
        """Identity of sample ``index`` without reading any array: ``index``, ``scene_id``,
        ``frame_id``, ``seed`` (the generation seed of the dataset), ``end_effector``."""
        scene, frame = self.locate(index)
        return {"index": self._check_index(index), "scene_id": scene, "frame_id": frame,
                "seed": self.generation_seed, "end_effector": self.end_effector}

    def _finish(self, sample: dict[str, Any], index: int) -> dict[str, Any]:
        sample["meta"] = self.meta(index)
        if self.transforms is not None:
            try:
                sample = call_transform(self.transforms, sample, lambda: self.rng(index, 1))
            except _READ_ERRORS as exc:  # the transform's own error, not the file's
                setattr(exc, _FROM_TRANSFORMS, True)
                raise
        return sample

    def _repr_extra(self) -> list[str]:
        return []

    def __repr__(self) -> str:
        lines = [f"{type(self).__name__}(", f"    root={str(self.root)!r}, split={self.split!r},",
                 f"    samples={len(self)} (frames) from {len(self.scene_ids)} scenes,"]
        lines += [f"    {line}," for line in self._repr_extra()]
        lines.append(f"    seed={self.seed}, epoch={self.epoch}, transforms={self.transforms!r}")
        return "\n".join(lines) + "\n)"
