"""The ``simmees generate`` driver: validate, resume, fan scenes out to a process pool, keep the
manifest (issue 6, docs/format.md).

One process drives the run and alone writes ``manifest.json``; workers (spawn context, one
pybullet client each, :func:`simmees.generation.pipeline.init_worker`) generate and write scene
files atomically. A scene is done when its file is complete and carries the run's config hash;
everything else is (re)generated. Library code: it logs, the CLI prints.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from simmees import __version__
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

__all__ = ["GenerateError", "RunSummary", "validate_config", "generate"]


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


def _prepare_folder(out: Path) -> Path:
    scene_dir = out / "scenes"
    try:
        scene_dir.mkdir(parents=True, exist_ok=True)
        probe = scene_dir / f".write_test{os.getpid()}"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as exc:
        raise GenerateError(f"cannot write to output folder {out}: "
                            f"{exc.strerror or exc}") from None
    for tmp in scene_dir.glob("*.h5.tmp*"):  # left by killed runs whose process is gone
        pid = tmp.name.rsplit(".tmp", 1)[-1]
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


def _open_manifest(out: Path, cfg: Config, fingerprint: str, force: bool) -> dict:
    h = config_hash(cfg)
    fresh = new_manifest(config_to_dict(cfg), h, cfg.seed, fingerprint, cfg.num_scenes,
                         __version__)
    if not (out / MANIFEST).exists():
        return fresh
    try:
        old = read_manifest(out)
    except (OSError, ValueError) as exc:
        if not force:
            raise GenerateError(f"{out / MANIFEST} is unreadable ({exc}); use another --out or "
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
    progress: bool = True,
) -> RunSummary:
    """Generate (or finish) the dataset ``cfg`` describes in ``out``; see the module docstring.

    ``workers``: processes (default: the CPU cores; 1 runs in this process).
    """
    from tqdm import tqdm

    from simmees.generation import physics, pipeline

    validate_config(cfg)
    out = Path(out)
    if workers is not None and workers < 1:
        raise GenerateError(f"--workers must be >= 1, got {workers}")
    t0 = time.perf_counter()
    library = _library(cfg.library)
    manifest = _open_manifest(out, cfg, library.fingerprint, force)
    scene_dir = _prepare_folder(out)
    write_manifest(out, manifest)
    write_splits(out, cfg.num_scenes)
    h = manifest["config_hash"]
    summary = RunSummary(out=out, scenes=cfg.num_scenes)
    todo = []
    for sid in range(cfg.num_scenes):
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
    write_manifest(out, manifest)
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    log.info("%d scenes: %d to generate, %d done; %d worker(s)", cfg.num_scenes, len(todo),
             summary.skipped, n_workers)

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
        write_manifest(out, manifest)
        bar.update(1)

    # workers log warnings (debug with -v); the per-scene lines come from this process
    level = logging.getLogger().getEffectiveLevel()
    args = (config_to_dict(cfg), cfg.library, level if level <= logging.DEBUG else logging.WARNING)
    bar = tqdm(total=cfg.num_scenes, initial=summary.skipped, desc="scenes", unit="scene",
               disable=not progress)
    try:
        if not todo:
            pass
        elif n_workers == 1:  # in this process, with the library already loaded
            pipeline._WORKER.update(config=cfg, library=library, client=physics.connect()[0])
            try:
                for sid in todo:
                    try:
                        finished(sid, pipeline.run_scene_job(sid, str(scene_dir)), None)
                    except Exception as exc:  # one bad scene must not end the run
                        finished(sid, None, f"{type(exc).__name__}: {exc}")
            finally:
                physics.disconnect(pipeline._WORKER.pop("client"))
        else:
            ctx = mp.get_context("spawn")
            with cf.ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=pipeline.init_worker,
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


def _index(path: Path) -> dict | None:
    """The manifest entry of a complete scene file (None if it cannot be read)."""
    from simmees.datasets.format import read_scene
    from simmees.generation.pipeline import scene_summary

    try:
        return scene_summary(read_scene(path, frames=False))
    except (OSError, ValueError, KeyError):
        return None
