"""``simmees <verb>``: the command-line interface.

Verbs so far: ``demo``, ``scenes`` (drop and settle scenes), ``objects`` (list / import),
``config`` (show / save a preset). Library code logs; this module prints the summaries.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

log = logging.getLogger("simmees")


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def _load_cfg(args: argparse.Namespace):
    from simmees.config import get_preset, load_config

    cfg = get_preset(args.preset)
    if getattr(args, "config", None):
        cfg = load_config(args.config, base=cfg)
    if getattr(args, "seed", None) is not None:
        cfg.seed = args.seed
    if getattr(args, "scenes", None) is not None:
        if args.scenes < 1:
            raise CliError(f"--scenes must be a positive number of scenes, got {args.scenes}")
        cfg.num_scenes = args.scenes
    return cfg


def _library(spec: str):
    from simmees.assets import ObjectLibrary

    if spec == "builtin":
        return ObjectLibrary.builtin()
    path = Path(spec)
    if not path.is_dir():
        raise CliError(f"object library {spec!r} is neither 'builtin' nor a folder of meshes")
    return ObjectLibrary.from_folder(path)


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


def cmd_scenes(args: argparse.Namespace) -> int:
    """Drop and settle scenes; one JSON per scene, written atomically, finished ones skipped."""
    from tqdm import tqdm

    from simmees.config import config_hash, config_to_dict
    from simmees.generation import physics
    from simmees.generation.scene import Scene, generate_scene

    cfg = _load_cfg(args)
    out = Path(args.out)
    scene_dir = out / "scenes"
    try:
        scene_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create output folder {scene_dir}: {exc.strerror}") from None
    t0 = time.perf_counter()
    library = _library(cfg.library)
    log.info("%r (%.1f s to load)", library, time.perf_counter() - t0)
    meta = {"config_hash": config_hash(cfg), "config": config_to_dict(cfg),
            "library_fingerprint": library.fingerprint}
    meta_path = out / "scenes.json"
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old.get("config_hash") != meta["config_hash"] and not args.force:
            raise CliError(
                f"{out} holds scenes made with another config (hash {old.get('config_hash')}, "
                f"now {meta['config_hash']}); use another --out or pass --force to overwrite"
            )
    _write_json_atomic(meta_path, meta)

    client, _ = physics.connect()
    scenes, skipped, t_gen = [], 0, time.perf_counter()
    try:
        for scene_id in tqdm(range(cfg.num_scenes), desc="scenes", unit="scene",
                             disable=args.quiet):
            path = scene_dir / f"scene_{scene_id:06d}.json"
            if path.exists() and not args.force:
                try:
                    scenes.append(Scene.from_dict(json.loads(path.read_text())))
                    skipped += 1
                    continue
                except (ValueError, KeyError):
                    log.warning("%s is unreadable; regenerating it", path)
            t = time.perf_counter()
            scene = generate_scene(library, scene_id, cfg.seed, cfg, client=client)
            _write_json_atomic(path, scene.to_dict())
            scenes.append(scene)
            log.info(
                "scene %d: %d objects kept (%d removed), settled in %.2f s simulated, %.2f s wall",
                scene_id, scene.num_instances, len(scene.removed), scene.settle_time,
                time.perf_counter() - t,
            )
    finally:
        physics.disconnect(client)
    _print_scene_summary(scenes, skipped, time.perf_counter() - t_gen, out)
    return 0


def _print_scene_summary(scenes, skipped: int, seconds: float, out: Path) -> None:
    import numpy as np

    kept = [s.num_instances for s in scenes]
    levels = np.bincount([i.level for s in scenes for i in s.instances], minlength=4)[1:]
    masses = [i.mass for s in scenes for i in s.instances]
    removed = sum(len(s.removed) for s in scenes)
    print(f"{len(scenes)} scenes in {out} ({skipped} already done), {seconds:.1f} s")
    if scenes:
        print(f"  objects per scene: min {min(kept)}, mean {np.mean(kept):.1f}, max {max(kept)};"
              f" {removed} removed while settling")
        print(f"  objects by level 1/2/3: {levels[0]}/{levels[1]}/{levels[2]}; "
              f"mass median {np.median(masses):.3f} kg")


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on the built-in objects with the demo preset."""
    args.preset = "demo"
    args.config = None
    args.seed = None
    args.scenes = None
    return cmd_scenes(args)


def cmd_objects(args: argparse.Namespace) -> int:
    from simmees.assets import ObjectLibrary

    if args.objects_verb == "list":
        lib = _library(args.library)
        print(lib)
        for asset in lib:
            if args.level and asset.level != args.level:
                continue
            if args.category and asset.category != args.category:
                continue
            print(f"{asset.object_id:5d}  L{asset.level}  {asset.category:<22} {asset.name:<28}"
                  f" {asset.material}")
        return 0
    if args.objects_verb == "import":
        from simmees.assets.importer import import_objects

        if not Path(args.src).is_dir():
            raise CliError(f"{args.src} is not a folder of meshes (OBJ, STL, PLY, GLB)")
        report = import_objects(Path(args.src), Path(args.dst), scale=args.scale)
        for err in report.errors:
            print(f"skipped {err}")
        print(f"imported {len(report.imported)} meshes into {args.dst}, "
              f"{len(report.errors)} skipped")
        if not report.imported:
            return 1
        print(ObjectLibrary.from_folder(Path(args.dst), scale=1.0))
        return 0
    raise CliError(f"unknown objects verb {args.objects_verb!r}")


def cmd_config(args: argparse.Namespace) -> int:
    from simmees.config import config_to_dict, save_config

    cfg = _load_cfg(args)
    if args.save:
        save_config(cfg, args.save)
        print(f"wrote {args.save}")
    else:
        import tomli_w

        print(tomli_w.dumps(config_to_dict(cfg)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from simmees import __version__

    parser = argparse.ArgumentParser(prog="simmees", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"simmees {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    sub = parser.add_subparsers(dest="verb", required=True)

    def run_options(p: argparse.ArgumentParser, out_required: bool = True) -> None:
        p.add_argument("--preset", default="demo", help="paper or demo (default demo)")
        p.add_argument("--config", help="TOML/YAML/JSON file overriding the preset")
        p.add_argument("--seed", type=int, help="base seed")
        p.add_argument("--scenes", type=int, help="number of scenes")
        if out_required:
            p.add_argument("--out", required=True, help="output folder")
            p.add_argument("--force", action="store_true", help="overwrite a different config")

    p = sub.add_parser("demo", help="settle a few demo scenes with the built-in objects")
    p.add_argument("--out", default="demo_data")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("scenes", help="drop and settle cluttered scenes")
    run_options(p)
    p.set_defaults(func=cmd_scenes)

    p = sub.add_parser("objects", help="list or import objects")
    osub = p.add_subparsers(dest="objects_verb", required=True)
    q = osub.add_parser("list", help="list the objects of a library")
    q.add_argument("--library", default="builtin", help="'builtin' or a folder of meshes")
    q.add_argument("--level", type=int, choices=(1, 2, 3))
    q.add_argument("--category")
    q = osub.add_parser("import", help="validate meshes (OBJ/STL/PLY/GLB) into a library folder")
    q.add_argument("src")
    q.add_argument("dst")
    q.add_argument("--scale", type=float, default=1.0,
                   help="multiply coordinates by this (0.001 for millimetre files)")
    p.set_defaults(func=cmd_objects)

    p = sub.add_parser("config", help="print or save a preset's full config")
    run_options(p, out_required=False)
    p.add_argument("--save", help="write to this .toml/.yaml/.json instead of printing")
    p.set_defaults(func=cmd_config)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from simmees.config import ConfigError

    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except (CliError, ConfigError) as exc:
        print(f"simmees {args.verb}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
