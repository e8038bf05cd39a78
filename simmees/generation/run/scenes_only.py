"""``simmees scenes``: drop and settle scenes only, one JSON per scene (:meth:`Scene.to_dict
<simmees.generation.scene.model.Scene.to_dict>`), written atomically; finished ones are kept
and skipped when the folder's ``scenes.json`` carries the same config hash."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from simmees._io import write_json_atomic
from simmees.assets.library import load_library
from simmees.config import Config, config_hash, config_to_dict
from simmees.generation import physics
from simmees.generation.run.errors import GenerateError
from simmees.generation.run.folder import run_lock
from simmees.generation.scene import Scene, generate_scene

log = logging.getLogger(__name__)

__all__ = ["settle_scenes"]


def settle_scenes(cfg: Config, out: str | Path, force: bool = False,
                  progress: bool = True) -> tuple[list[Scene], int]:
    """Settle scenes ``0 .. cfg.num_scenes - 1`` into ``out/scenes/scene_NNNNNN.json``; returns
    (all scenes, how many were already done). Refuses a folder made with another config
    unless ``force``, and a folder that another ``simmees scenes`` run is writing (the lock
    ``out/.scenes.json.lock``, as ``generate`` locks its manifest)."""
    out = Path(out)
    scene_dir = out / "scenes"
    try:
        scene_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GenerateError(f"cannot create output folder {scene_dir}: {exc.strerror}") from None
    with run_lock(out, "scenes.json"):  # two runs on one folder would race on every scene
        return _settle_scenes(cfg, out, scene_dir, force, progress)


def _settle_scenes(cfg: Config, out: Path, scene_dir: Path, force: bool, progress: bool
                   ) -> tuple[list[Scene], int]:
    from tqdm import tqdm

    t0 = time.perf_counter()
    library = load_library(cfg.library)
    log.info("%r (%.1f s to load)", library, time.perf_counter() - t0)
    meta = {"config_hash": config_hash(cfg), "config": config_to_dict(cfg),
            "library_fingerprint": library.fingerprint}
    meta_path = out / "scenes.json"
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old.get("config_hash") != meta["config_hash"] and not force:
            raise GenerateError(
                f"{out} holds scenes made with another config (hash {old.get('config_hash')}, "
                f"now {meta['config_hash']}); use another --out or pass --force to overwrite")
    write_json_atomic(meta_path, meta)
    client, _ = physics.connect()
    scenes, skipped = [], 0
    try:
        for scene_id in tqdm(range(cfg.num_scenes), desc="scenes", unit="scene",
                             disable=not progress):
            path = scene_dir / f"scene_{scene_id:06d}.json"
            if path.exists() and not force:
                try:
                    scenes.append(Scene.from_dict(json.loads(path.read_text())))
                    skipped += 1
                    continue
                except (ValueError, KeyError):
                    log.warning("%s is unreadable; regenerating it", path)
            t = time.perf_counter()
            scene = generate_scene(library, scene_id, cfg.seed, cfg, client=client)
            write_json_atomic(path, scene.to_dict())
            scenes.append(scene)
            log.info(
                "scene %d: %d objects kept (%d removed), settled in %.2f s simulated, %.2f s wall",
                scene_id, scene.num_instances, len(scene.removed), scene.settle_time,
                time.perf_counter() - t)
    finally:
        physics.disconnect(client)
    return scenes, skipped
