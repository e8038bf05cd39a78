"""The ``simmees generate`` driver: validate, resume, fan scenes out to a process pool, keep the
manifest (issue 6, docs/format.md).

One process drives the run and alone writes ``manifest.json``; workers (spawn context, one
pybullet client each, :func:`simmees.generation.pipeline.init_worker`) generate and write scene
files atomically. A scene is done when its file is complete and carries the run's config hash;
everything else is (re)generated. Library code: it logs, the CLI prints.

Scale-out: with ``shard_index``/``num_shards`` a run takes only the scene ids
``i % num_shards == shard_index`` and keeps its own ``manifest.shard-I-of-N.json`` (so shards
started by any scheduler never write the same file); :func:`merge_shards` folds them into
``manifest.json`` + splits. ``backend="ray"`` runs the same per-scene jobs on Ray actors
(:mod:`simmees.generation.ray_backend`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import logging
import multiprocessing as mp
import os
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from simmees import __version__
from simmees._io import write_json_atomic
from simmees.assets.end_effectors import END_EFFECTORS
from simmees.config import Config, config_hash, config_to_dict
from simmees.datasets.format import scene_file_status, scene_filename
from simmees.datasets.manifest import (
    MANIFEST,
    new_manifest,
    read_manifest,
    write_manifest,
    write_splits,
)

log = logging.getLogger(__name__)

__all__ = [
    "GenerateError",
    "RunSummary",
    "MergeReport",
    "BACKENDS",
    "validate_config",
    "shard_ids",
    "shard_manifest_name",
    "generate",
    "merge_shards",
]

BACKENDS = ("local", "ray")
_SHARD = re.compile(r"^manifest\.shard-(\d+)-of-(\d+)\.json$")

#: thread-count settings a worker process starts with (W workers -> W busy cores)
THREAD_VARS = ("SIMMEES_RAY_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
               "MKL_NUM_THREADS")


@contextlib.contextmanager
def _one_thread_per_worker():
    """Spawned workers inherit the environment before numpy/open3d load: one thread each, so W
    workers keep W cores busy instead of oversubscribing them; the caller's own is restored."""
    saved = {v: os.environ.get(v) for v in THREAD_VARS}
    for v, old in saved.items():
        if old is None:
            os.environ[v] = "1"
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)


class GenerateError(ValueError):
    """A bad request (config, folder): the message is one line naming the problem and the fix."""


@dataclass
class RunSummary:
    out: Path
    scenes: int = 0
    generated: int = 0
    skipped: int = 0
    failed: dict[int, str] = field(default_factory=dict)
    frames: int = 0
    candidates: dict[str, int] = field(default_factory=dict)
    positives: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    scene_seconds: list[float] = field(default_factory=list)


def validate_config(cfg: Config) -> None:
    """Raise :class:`GenerateError` for settings no run can use."""
    bad = [e for e in cfg.end_effectors if e not in END_EFFECTORS]
    if bad:
        raise GenerateError(f"unknown end effector(s) {', '.join(map(repr, bad))}; valid names: "
                            f"{', '.join(END_EFFECTORS)}")
    if not cfg.end_effectors:
        raise GenerateError(f"no end effectors selected; valid names: {', '.join(END_EFFECTORS)}")
    if len(set(cfg.end_effectors)) != len(cfg.end_effectors):
        raise GenerateError(f"end effectors listed twice: {', '.join(cfg.end_effectors)}")
    if cfg.num_scenes < 1:
        raise GenerateError(f"the number of scenes must be positive, got {cfg.num_scenes}")
    if cfg.frames.frames_per_scene < 0:
        raise GenerateError(f"frames per scene must be >= 0, got {cfg.frames.frames_per_scene}")
    if cfg.seed < 0:
        raise GenerateError(f"the seed must be >= 0, got {cfg.seed}")


def shard_ids(num_scenes: int, shard_index: int | None, num_shards: int | None) -> list[int]:
    """Scene ids of one shard: ``i % num_shards == shard_index`` (all ids without sharding)."""
    if num_shards is None:
        return list(range(num_scenes))
    return [i for i in range(num_scenes) if i % num_shards == shard_index]


def shard_manifest_name(shard_index: int, num_shards: int) -> str:
    """``manifest.shard-I-of-N.json``: the manifest one shard writes (merged by
    :func:`merge_shards` into ``manifest.json``)."""
    return f"manifest.shard-{shard_index}-of-{num_shards}.json"


def _validate_shard(shard_index: int | None, num_shards: int | None) -> None:
    if (shard_index is None) != (num_shards is None):
        raise GenerateError("--shard-index and --num-shards go together; pass both or neither")
    if num_shards is None:
        return
    if num_shards < 1:
        raise GenerateError(f"--num-shards must be >= 1, got {num_shards}")
    if not 0 <= shard_index < num_shards:
        raise GenerateError(f"--shard-index must be in 0..{num_shards - 1}, got {shard_index}")


def _write_json_atomic(path: Path, data: dict) -> None:
    data["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    write_json_atomic(path, data, indent=1, sort_keys=True)


def _prepare_folder(out: Path, ids: list[int] | None = None) -> Path:
    """Create ``out/scenes`` (checking it is writable) and remove the temp files of dead
    processes, only those of scenes ``ids`` when given (a shard never touches another shard's
    temp files, which may belong to a live process on another host)."""
    scene_dir = out / "scenes"
    try:
        scene_dir.mkdir(parents=True, exist_ok=True)
        probe = scene_dir / f".write_test{os.getpid()}"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as exc:
        raise GenerateError(f"cannot write to output folder {out}: "
                            f"{exc.strerror or exc}") from None
    mine = None if ids is None else {scene_filename(i) for i in ids}
    for tmp in scene_dir.glob("*.h5.tmp*"):  # left by killed runs whose process is gone
        stem, pid = tmp.name.rsplit(".tmp", 1)
        if mine is not None and stem not in mine:
            continue
        if pid.isdigit() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)
    return scene_dir


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _open_manifest(
    out: Path, cfg: Config, fingerprint: str, force: bool, name: str = MANIFEST,
    ids: list[int] | None = None,
) -> dict:
    """The run's manifest (``name`` in ``out``), keeping the entries of an existing one with the
    same config hash; only scenes ``ids`` when given (a shard). Refuses another config unless
    ``force``; a shard also checks a merged ``manifest.json`` beside it."""
    h = config_hash(cfg)
    fresh = new_manifest(config_to_dict(cfg), h, cfg.seed, fingerprint, cfg.num_scenes,
                         __version__)
    if ids is not None:
        fresh["scenes"] = {str(i): {"status": "pending"} for i in ids}
    if name != MANIFEST and (out / MANIFEST).exists() and not force:
        try:
            merged = read_manifest(out).get("config_hash")
        except (OSError, ValueError):
            merged = None
        if merged not in (None, h):
            raise GenerateError(
                f"{out} holds a dataset made with another config (hash {merged}, now {h}); use "
                "another --out or pass --force to regenerate it with this config")
    path = out / name
    if not path.exists():
        return fresh
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        if not force:
            raise GenerateError(f"{path} is unreadable ({exc}); use another --out or "
                                "pass --force to start a new manifest") from None
        return fresh
    if old.get("config_hash") != h and not force:
        raise GenerateError(
            f"{out} holds a dataset made with another config (hash {old.get('config_hash')}, "
            f"now {h}); use another --out or pass --force to regenerate it with this config")
    if old.get("config_hash") == h:
        for sid, entry in old.get("scenes", {}).items():
            if sid in fresh["scenes"]:
                fresh["scenes"][sid] = entry
        fresh["created"] = old.get("created", fresh["created"])
    return fresh


def _library(spec: str):
    from simmees.assets import ObjectLibrary

    if spec == "builtin":
        return ObjectLibrary.builtin()
    if not Path(spec).is_dir():
        raise GenerateError(f"object library {spec!r} is neither 'builtin' nor a folder of meshes")
    return ObjectLibrary.from_folder(Path(spec))


def _scene_line(sid: int, e: dict) -> str:
    labels = " ".join(f"{n} {e['positives'][n]}/{e['candidates'][n]}" for n in e["candidates"])
    return (f"scene {sid}: {e['num_instances']} objects, {e['num_frames']} frames, positives/"
            f"candidates {labels}, {e['seconds']:.1f} s")


def generate(
    cfg: Config, out: str | Path, workers: int | None = None, force: bool = False,
    progress: bool = True, shard_index: int | None = None, num_shards: int | None = None,
    backend: str = "local", ray_address: str | None = None,
) -> RunSummary:
    """Generate (or finish) the dataset ``cfg`` describes in ``out``; see the module docstring.

    ``workers``: processes (default: the CPU cores; 1 runs in this process) or, with
    ``backend="ray"``, Ray actors (default: the cluster's CPUs). ``shard_index`` /
    ``num_shards``: generate only the scene ids ``i % num_shards == shard_index`` and keep their
    index in ``manifest.shard-I-of-N.json`` (fold with :func:`merge_shards`), so shards may run
    concurrently into one folder. ``progress``: tqdm bars (scenes; and candidates within a scene
    when the scenes run in this process). ``ray_address``: an existing cluster (``auto``,
    ``HOST:PORT`` or ``ray://HOST:PORT``; default a local instance); ``out`` must then be on
    storage every node writes to.
    """
    from tqdm import tqdm

    from simmees.generation import physics, pipeline

    validate_config(cfg)
    _validate_shard(shard_index, num_shards)
    if backend not in BACKENDS:
        raise GenerateError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    if backend == "ray":
        from simmees.generation.ray_backend import require_ray

        require_ray()  # fail before any work with the install hint
    out = Path(out)
    if workers is not None and workers < 1:
        raise GenerateError(f"--workers must be >= 1, got {workers}")
    t0 = time.perf_counter()
    sharded = num_shards is not None
    ids = shard_ids(cfg.num_scenes, shard_index, num_shards)
    name = shard_manifest_name(shard_index, num_shards) if sharded else MANIFEST
    library = _library(cfg.library)
    manifest = _open_manifest(out, cfg, library.fingerprint, force, name,
                              ids if sharded else None)
    if sharded:
        manifest["shard"] = {"index": shard_index, "count": num_shards}
    scene_dir = _prepare_folder(out, ids if sharded else None)

    def save() -> None:
        if sharded:
            _write_json_atomic(out / name, manifest)
        else:
            write_manifest(out, manifest)

    save()
    if not sharded:
        write_splits(out, cfg.num_scenes)
    h = manifest["config_hash"]
    summary = RunSummary(out=out, scenes=len(ids))
    todo = []
    for sid in ids:
        path = scene_dir / scene_filename(sid)
        entry = manifest["scenes"][str(sid)]
        if scene_file_status(path, h) == "complete":
            if entry.get("status") != "complete":  # finished by a killed run: index it
                entry = _index(path)
            if entry is not None:
                manifest["scenes"][str(sid)] = entry
                summary.skipped += 1
                continue
        todo.append(sid)
    save()
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    log.info("%d scenes%s: %d to generate, %d done; %s backend, %d worker(s)", len(ids),
             f" (shard {shard_index} of {num_shards})" if sharded else "", len(todo),
             summary.skipped, backend, n_workers)

    def finished(sid: int, entry: dict | None, error: str | None) -> None:
        if error is not None:
            manifest["scenes"][str(sid)] = {"status": "failed", "error": error}
            summary.failed[sid] = error
            log.error("scene %d failed: %s", sid, error)
        else:
            manifest["scenes"][str(sid)] = entry
            summary.generated += 1
            summary.scene_seconds.append(entry["seconds"])
            log.info(_scene_line(sid, entry))
        save()
        bar.update(1)

    # workers log warnings (debug with -v); the per-scene lines come from this process
    level = logging.getLogger().getEffectiveLevel()
    args = (config_to_dict(cfg), cfg.library, level if level <= logging.DEBUG else logging.WARNING)
    bar = tqdm(total=len(ids), initial=summary.skipped, desc="scenes", unit="scene",
               disable=not progress)
    try:
        if not todo:
            pass
        elif backend == "ray":
            from simmees.generation.ray_backend import run_on_ray

            run_on_ray(todo, args, str(scene_dir), finished, workers=workers,
                       address=ray_address)
        elif n_workers == 1:  # in this process, with the library already loaded
            pipeline._WORKER.update(config=cfg, library=library, client=physics.connect()[0])
            try:
                for sid in todo:
                    try:
                        with _trial_bar(progress, sid) as on_trial:
                            entry = pipeline.run_scene_job(sid, str(scene_dir), on_trial)
                        finished(sid, entry, None)
                    except Exception as exc:  # one bad scene must not end the run
                        finished(sid, None, f"{type(exc).__name__}: {exc}")
            finally:
                physics.disconnect(pipeline._WORKER.pop("client"))
        else:
            ctx = mp.get_context("spawn")
            with _one_thread_per_worker(), cf.ProcessPoolExecutor(
                    n_workers, mp_context=ctx, initializer=pipeline.init_worker,
                    initargs=args) as pool:
                futures = {pool.submit(pipeline.run_scene_job, s, str(scene_dir)): s for s in todo}
                try:
                    for fut in cf.as_completed(futures):
                        exc = fut.exception()
                        finished(futures[fut], None if exc else fut.result(),
                                 f"{type(exc).__name__}: {exc}" if exc else None)
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    finally:
        bar.close()
    for entry in manifest["scenes"].values():
        if entry.get("status") != "complete":
            continue
        summary.frames += entry["num_frames"]
        for n, m in entry["candidates"].items():
            summary.candidates[n] = summary.candidates.get(n, 0) + m
            summary.positives[n] = summary.positives.get(n, 0) + entry["positives"][n]
    summary.seconds = time.perf_counter() - t0
    return summary


@contextlib.contextmanager
def _trial_bar(progress: bool, scene_id: int) -> Iterator[Callable[[], None] | None]:
    """A tqdm bar of the dynamics trials within one scene (``position=1``, ``leave=False``),
    for scenes run in this process only: bars from several worker processes would garble the
    terminal, so pool / Ray workers run without one. Yields the per-trial callback."""
    if not progress:
        yield None
        return
    from tqdm import tqdm

    with tqdm(desc=f"scene {scene_id} trials", unit="trial", position=1, leave=False) as bar:
        yield lambda: bar.update(1)


def _index(path: Path) -> dict | None:
    """The manifest entry of a complete scene file (None if it cannot be read)."""
    from simmees.datasets.format import read_scene
    from simmees.generation.pipeline import scene_summary

    try:
        return scene_summary(read_scene(path, frames=False))
    except (OSError, ValueError, KeyError):
        return None


@dataclass
class MergeReport:
    """Result of :func:`merge_shards`: the shards found (index -> count), the scene counts, and
    one line per ``problems`` (missing shards, scenes not complete)."""

    out: Path
    shards: list[int] = field(default_factory=list)
    num_shards: int = 0
    complete: int = 0
    scenes: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def merge_shards(out: str | Path) -> MergeReport:
    """Fold the shard manifests ``manifest.shard-I-of-N.json`` of ``out`` into ``manifest.json``
    and write ``splits/*.txt``. Scene files are the ground truth: a complete file with the run's
    config hash that a killed shard did not list is indexed. The shard manifests are kept (a
    shard may be rerun and the folder merged again). Raises :class:`GenerateError` when there is
    no shard manifest or the shards disagree (config hash, shard count); missing shards and
    incomplete scenes are reported in :attr:`MergeReport.problems`."""
    out = Path(out)
    found: dict[int, dict] = {}
    counts = set()
    for path in sorted(out.glob("manifest.shard-*-of-*.json")):
        m = _SHARD.match(path.name)
        if not m:
            continue
        try:
            found[int(m.group(1))] = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise GenerateError(f"{path} is unreadable ({exc}); rerun that shard") from None
        counts.add(int(m.group(2)))
    if not found:
        raise GenerateError(f"{out} has no shard manifests (manifest.shard-I-of-N.json); run "
                            "`simmees generate ... --shard-index I --num-shards N` first")
    if len(counts) != 1:
        raise GenerateError(f"{out} holds shards of different splits (--num-shards "
                            f"{sorted(counts)}); remove the stale manifest.shard-* files")
    hashes = {m["config_hash"] for m in found.values()}
    if len(hashes) != 1:
        raise GenerateError(f"the shards in {out} were made with different configs (hashes "
                            f"{sorted(hashes)}); rerun them with one config")
    n = counts.pop()
    first = found[min(found)]
    h = first["config_hash"]
    manifest = {k: v for k, v in first.items() if k not in ("shard", "scenes", "updated")}
    num = int(first["num_scenes"])
    manifest["scenes"] = {str(i): {"status": "pending"} for i in range(num)}
    manifest["created"] = min(m.get("created", "") for m in found.values())
    for m in found.values():
        for sid, entry in m.get("scenes", {}).items():
            if sid in manifest["scenes"]:
                manifest["scenes"][sid] = entry
    scene_dir = out / "scenes"
    for sid in range(num):
        entry = manifest["scenes"][str(sid)]
        path = scene_dir / scene_filename(sid)
        if entry.get("status") != "complete" and scene_file_status(path, h) == "complete":
            entry = _index(path) or entry
            manifest["scenes"][str(sid)] = entry
    rep = MergeReport(out=out, shards=sorted(found), num_shards=n, scenes=num)
    missing = sorted(set(range(n)) - set(found))
    if missing:
        rep.problems.append(f"shard(s) {', '.join(map(str, missing))} of {n} have not run "
                            "(no manifest.shard file)")
    bad = [int(s) for s, e in manifest["scenes"].items() if e.get("status") != "complete"]
    rep.complete = num - len(bad)
    if bad:
        more = " ..." if len(bad) > 20 else ""
        rep.problems.append(f"{len(bad)} scene(s) not complete: "
                            f"{', '.join(map(str, sorted(bad)[:20]))}{more}; rerun their shard")
    write_manifest(out, manifest)
    write_splits(out, num)
    log.info("merged %d/%d shard(s) of %s: %d/%d scenes complete", len(found), n, out,
             rep.complete, num)
    return rep
