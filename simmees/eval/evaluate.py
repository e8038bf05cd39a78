"""The evaluation driver: a submission × a dataset split → a results JSON (docs/evaluation.md).

One job per (scene, frame), spread over worker processes (each with its own pybullet client, a
cached static twin of the scene it is on, and that scene's trial worlds: one pybullet client per
end effector, built and warmed up once per scene and reused for every frame of it). Finished
frames are appended to ``<out>.frames.jsonl`` as they complete, so a killed run resumes where it
stopped; a frame is reused only if the settings and the frame's submission files are unchanged
(sha1 of their bytes).
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing as mp
import os
import platform
import time
from dataclasses import asdict
from importlib import metadata
from pathlib import Path

import numpy as np

from simmees._io import write_json_atomic
from simmees.assets.end_effectors import get_end_effector, register_specs
from simmees.assets.library import load_library
from simmees.datasets.format import scene_filename
from simmees.eval.metrics import summarize_all
from simmees.eval.protocol import ProtocolConfig, prepare_frame
from simmees.eval.submission import (
    SubmissionError,
    check_submission,
    frame_path,
    load_frame,
    split_coverage,
    split_scenes,
)

log = logging.getLogger(__name__)

__all__ = ["DataError", "evaluate", "settings_of", "package_versions", "evaluate_frame"]

_PACKAGES = ("simmees", "numpy", "scipy", "pybullet", "trimesh", "h5py", "python-fcl", "embreex",
             "open3d")


class DataError(ValueError):
    """A dataset scene file that cannot be evaluated on (truncated, corrupted, fewer frames than
    the manifest says); the message names the file."""


def package_versions() -> dict[str, str]:
    """Versions of the packages whose behaviour affects scores (``"-"`` if not installed)."""
    out = {"python": platform.python_version()}
    for p in _PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "-"
    return out


def settings_of(manifest: dict, protocol: ProtocolConfig, split: str) -> dict:
    """Every setting that affects a score: the protocol, the dataset's collision / seal /
    dynamics config (physics step, solver iterations, limits), seed, hashes, trial mode."""
    cfg = manifest["config"]
    return {
        "protocol": asdict(protocol), "split": split, "dynamics_mode": "clutter",
        "collision": cfg.get("collision"), "seal": cfg.get("seal"),
        "dynamics": cfg.get("dynamics"), "dataset_seed": manifest.get("seed"),
        "config_hash": manifest.get("config_hash"),
        "library_fingerprint": manifest.get("library_fingerprint"),
        "format_version": manifest.get("format_version"),
    }


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def _file_sha(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest() if path.exists() else "-"


# --- worker side -----------------------------------------------------------------------------
_W: dict = {}
#: keep each scene's trial worlds between frames (False: rebuild per frame and end effector, as
#: before; same verdicts, kept for benchmarks/bench_eval.py's comparison)
REUSE_TRIAL_WORLDS = True


def _init(data: str, pred: str, ees: list[str], protocol: dict, log_level: int) -> None:
    from simmees.config import config_from_manifest
    from simmees.datasets.manifest import read_manifest
    from simmees.generation import physics

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("simmees").setLevel(log_level)
    _release()
    man = read_manifest(data)
    register_specs(man["config"].get("end_effector_specs"))
    _W.update(data=Path(data), pred=Path(pred), ees=ees, protocol=ProtocolConfig(**protocol),
              config=config_from_manifest(man["config"]),
              library=load_library(man["config"]["library"]), client=physics.connect()[0],
              scene=None)


def _init_pool_worker(*args) -> None:
    """:func:`_init` in a pool worker, which leaves Ctrl-C to the driving process."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init(*args)


def _release() -> None:
    """Close this process's evaluation clients and kept trial worlds (if any)."""
    from simmees.generation import physics

    cached = _W.pop("scene", None)
    if cached is not None:
        cached[2].close()
    client = _W.pop("client", None)
    if client is not None:
        physics.disconnect(client)


def _context(scene_id: int):
    from simmees.datasets.format import read_scene
    from simmees.eval.judge import JudgeContext

    cached = _W.get("scene")
    if cached is None or cached[0] != scene_id:
        if cached is not None:
            cached[2].close()
            _W["scene"] = None
        path = _W["data"] / "scenes" / scene_filename(scene_id)
        try:
            rec = read_scene(path, frames=False)
        except (OSError, KeyError, ValueError, IndexError) as exc:
            raise DataError(f"{path}: unreadable scene file ({type(exc).__name__}: {exc}); "
                            f"check the dataset with `simmees verify {_W['data']}`") from None
        ctx = JudgeContext.from_record(rec, _W["library"], _W["config"], _W["client"],
                                       reuse_worlds=REUSE_TRIAL_WORLDS)
        _W["scene"] = (scene_id, rec, ctx)
    return _W["scene"][1], _W["scene"][2]


def evaluate_frame(job: tuple[int, int, str]) -> list[dict]:
    """Frame records (one per end effector) of frame ``job = (scene, frame, split)``."""
    from simmees.eval.judge import judge

    sid, fid, split = job
    rec, ctx = _context(sid)
    if not 0 <= fid < rec.num_frames:
        path = _W["data"] / "scenes" / scene_filename(sid)
        raise DataError(f"{path} holds {rec.num_frames} frames but the manifest lists frame "
                        f"{fid}; check the dataset with `simmees verify {_W['data']}`")
    t0 = time.perf_counter()
    vis_px = np.asarray(rec.frames["visible_pixels"][fid])
    inst = rec.instances
    visible = inst["instance_id"][vis_px >= _W["protocol"].min_visible_pixels]
    level_of = {int(i): int(lv) for i, lv in zip(inst["instance_id"], inst["level"], strict=True)}
    out = []
    for ee in _W["ees"]:
        t = time.perf_counter()
        rows = load_frame(_W["pred"], ee, sid, fid)
        prep = prepare_frame(rows, ee, rec.frames["cam_pose"][fid], rec.cloud["points"],
                             rec.cloud["instance_ids"], visible, _W["protocol"])
        v = judge(ctx, ee, prep.poses, prep.widths, prep.depths, prep.points, prep.normals,
                  prep.targets)
        out.append({
            "scene": sid, "frame": fid, "split": split, "end_effector": ee,
            "sha1": _file_sha(frame_path(_W["pred"], ee, sid, fid)),
            "submitted": prep.submitted, "scores": [float(s) for s in prep.scores],
            "success": [bool(s) for s in v.success],
            "targets": [int(x) for x in prep.targets],
            "levels": [level_of.get(int(x), 0) for x in prep.targets],
            "visible_levels": sorted({level_of[int(i)] for i in visible}),
            "reasons": [str(r) for r in v.reason],
            # per-stage verdicts (1 / 0 / -1 not run), for `simmees view --pred`
            "stages": {k: [int(x) for x in s] for k, s in v.stages.items()},
            "seconds": round(time.perf_counter() - t, 4),
        })
    log.debug("scene %d frame %d: %.2f s", sid, fid, time.perf_counter() - t0)
    return out


# --- driver ----------------------------------------------------------------------------------
def _frames_of(data: Path, split: str, manifest: dict) -> list[tuple[int, int, str]]:
    jobs = []
    for sid in split_scenes(data, split):
        e = manifest["scenes"].get(str(sid), {})
        if e.get("status") != "complete":
            log.warning("scene %d of split %s is not complete; skipped", sid, split)
            continue
        jobs += [(sid, f, split) for f in range(int(e.get("num_frames", 0)))]
    return jobs


def _load_done(path: Path, settings_hash: str, pred: Path, ees: list[str]) -> dict:
    done: dict[tuple[int, int], list[dict]] = {}
    if not path.exists():
        return done
    lines = path.read_text().splitlines()
    if not lines or json.loads(lines[0]).get("settings_hash") != settings_hash:
        log.info("%s was written with other settings; starting afresh", path)
        return done
    for line in lines[1:]:
        try:
            recs = json.loads(line)
        except json.JSONDecodeError:  # a line cut by a kill
            continue
        if sorted(r["end_effector"] for r in recs) != sorted(ees):
            continue
        if all(r["sha1"] == _file_sha(frame_path(pred, r["end_effector"], r["scene"],
                                                 r["frame"])) for r in recs):
            done[(recs[0]["scene"], recs[0]["frame"])] = recs
    return done


def _check_coverage(rep, pred: Path, data: Path, split: str, manifest: dict,
                    ees: list[str]) -> dict:
    """Refuse a submission that predicts no frame of ``split`` while it has files for other
    frames (made for another split); warn when it covers the split in part."""
    cov = {e: c for e, c in split_coverage(rep, data, split, manifest).items() if e in ees}
    if cov and not any(c.covered for c in cov.values()):
        raise SubmissionError(
            f"{pred} predicts no frame of split {split!r} of {data} "
            f"({'; '.join(c.line(e, split) for e, c in cov.items())}): it was made for another "
            "split; pass the split it was made for (--split)")
    for e, c in cov.items():
        if c.covered < c.frames or c.outside:
            log.warning("%s: %s (frames without a file score 0)", pred, c.line(e, split))
    return cov


def evaluate(pred: str | Path, data: str | Path, split: str = "test",
             out: str | Path | None = None, workers: int = 1,
             end_effectors: list[str] | None = None, protocol: ProtocolConfig | None = None,
             method: str | None = None, selection: dict[str, str] | None = None,
             progress: bool = False, max_frames: int | None = None) -> dict:
    """Evaluate submission ``pred`` on ``split`` of dataset ``data``; returns the results dict
    (and writes it to ``out`` as JSON, atomically, if given).

    ``end_effectors``: default every end effector in both the submission and the dataset;
    ``selection``: ``{"<scene>/<frame>": end_effector}`` for the modular system (default: max
    score); ``max_frames``: evaluate only the first frames of the split (quick looks).
    Raises :class:`SubmissionError` if :func:`check_submission` finds problems.
    """
    from simmees.config import config_from_dict, validate_config
    from simmees.datasets.manifest import read_manifest

    pred, data = Path(pred), Path(data)
    protocol = protocol or ProtocolConfig()
    t0 = time.perf_counter()
    manifest = read_manifest(data)
    validate_config(config_from_dict(manifest["config"]))  # the judge re-simulates with it
    rep = check_submission(pred, data, end_effectors)
    if not rep.ok:
        raise SubmissionError(f"{len(rep.problems)} problem(s) in {pred}:\n  "
                              + "\n  ".join(rep.problems[:20]))
    ees = [e for e in manifest["end_effectors"] if e in rep.files]
    if end_effectors:
        ees = [e for e in ees if e in end_effectors]
    for e in ees:
        get_end_effector(e)
    coverage = _check_coverage(rep, pred, data, split, manifest, ees)
    jobs = _frames_of(data, split, manifest)[:max_frames]
    settings = settings_of(manifest, protocol, split)
    shash = _hash({"settings": settings, "ees": ees})
    partial = Path(str(out) + ".frames.jsonl") if out else None
    done = _load_done(partial, shash, pred, ees) if partial else {}
    todo = [j for j in jobs if (j[0], j[1]) not in done]
    log.info("%s: %d frames × %d end effectors, %d already evaluated", pred, len(jobs), len(ees),
             len(jobs) - len(todo))
    if partial:
        partial.parent.mkdir(parents=True, exist_ok=True)
        with partial.open("w") as fh:
            fh.write(json.dumps({"settings_hash": shash}) + "\n")
            for recs in done.values():
                fh.write(json.dumps(recs) + "\n")
    args = (str(data), str(pred), ees, asdict(protocol),
            logging.getLogger("simmees").getEffectiveLevel())
    records = {k: v for k, v in done.items()}
    t_sim = time.perf_counter()
    if todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="evaluate", unit="frame", disable=not progress)
        fh = partial.open("a") if partial else None

        def finished(recs: list[dict]) -> None:
            records[(recs[0]["scene"], recs[0]["frame"])] = recs
            if fh:
                fh.write(json.dumps(recs) + "\n")
                fh.flush()
            bar.update(1)

        try:
            if workers <= 1:
                _init(*args)
                try:
                    for job in todo:
                        finished(evaluate_frame(job))
                finally:
                    _release()
            else:
                ctx = mp.get_context("spawn" if os.name != "posix" else "fork")
                with ctx.Pool(workers, initializer=_init_pool_worker, initargs=args) as pool:
                    for recs in pool.imap_unordered(evaluate_frame, todo, chunksize=1):
                        finished(recs)
        finally:
            bar.close()
            if fh:
                fh.close()
    seconds = time.perf_counter() - t_sim
    flat = [r for k in sorted(records) for r in records[k]]
    results = {
        "method": method or pred.name, "submission": str(pred), "data": str(data),
        "split": split, "end_effectors": ees, "settings": settings,
        "versions": package_versions(), "frames_evaluated": len(records),
        "seconds": round(time.perf_counter() - t0, 2),
        "seconds_per_frame_new": round(seconds / max(1, len(todo)), 3) if todo else None,
        "workers": int(workers),
        "coverage": {e: asdict(c) for e, c in coverage.items()},
        "summary": summarize_all(flat, selection), "frames": flat,
    }
    if out:
        write_json_atomic(out, results, indent=1)
    return results
