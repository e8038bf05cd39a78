"""One scene, end to end: settle → frames → fused cloud → candidates + analytic checks →
dynamics → a :class:`~simmees.datasets.format.SceneRecord` (docs/conventions.md, issue 6).

Every random draw comes from ``scene_rng(seed, scene_id, stage)`` (stages ``scene``, ``frames``,
``candidates``; dynamics trials are deterministic given the scene and the candidate), so a scene
is bit-identical whatever the worker or the order. Verdicts per candidate: 1 pass, 0 fail,
−1 not evaluated.

Dynamics (``stages/dynamics``, whole pile dynamic) runs on every candidate that passed the
method's analytic stages; with ``config.ablations`` also on the candidates that only an ablation's
analytic model passed (Dex-Net seal, primitive gripper), so each row of the paper's Table II has
its simulation pass rate. ``stages/dynamics_single`` (single-object ablation) runs on the
candidates that passed the method's analytic stages. ``label`` = method stages ∧ dynamics.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from simmees import __version__
from simmees import stages as st
from simmees.assets.end_effectors import get_end_effector
from simmees.assets.library import ObjectLibrary
from simmees.config import Config, config_hash
from simmees.datasets.format import EffectorRecord, SceneRecord, SceneWriter, scene_filename
from simmees.generation.analytic.geometry import SceneGeometry
from simmees.generation.analytic.verdicts import AnalyticResult, analyze_scene
from simmees.generation.dynamics.trials import simulate_grasps
from simmees.generation.render.cloud import fused_object_cloud
from simmees.generation.render.frames import render_frames
from simmees.generation.rng import scene_rng
from simmees.generation.scene import Scene, generate_scene

log = logging.getLogger(__name__)

__all__ = ["STAGE_TIMINGS", "process_scene", "scene_summary", "instance_arrays"]

def instance_arrays(scene: Scene) -> dict[str, np.ndarray]:
    """The scene's instances as column arrays (K rows, instance ids 1..K)."""
    inst = scene.instances
    k = len(inst)
    return {
        "instance_id": np.array([i.instance_id for i in inst], np.int32).reshape(k),
        "object_id": np.array([i.object_id for i in inst], np.int32).reshape(k),
        "name": np.array([i.name for i in inst], dtype=str).reshape(k),
        "category": np.array([i.category for i in inst], dtype=str).reshape(k),
        "category_id": np.array([i.category_id for i in inst], np.uint16).reshape(k),
        "level": np.array([i.level for i in inst], np.int8).reshape(k),
        "scale": np.array([i.scale for i in inst], np.float64).reshape(k),
        "mass": np.array([i.mass for i in inst], np.float64).reshape(k),
        "friction": np.array([i.friction for i in inst], np.float64).reshape(k),
        "pose": scene.poses.astype(np.float64).reshape(k, 4, 4),
    }


#: the top-level stages of ``meta["timings"]`` (wall seconds), whose sum is a scene's seconds
STAGE_TIMINGS = ("scene_s", "frames_s", "cloud_s", "analytic_s", "dynamics_s", "write_s")


class _Clock:
    """Wall and CPU seconds of named stages: ``with clock("frames"): ...`` adds
    ``timings["frames_s"]`` and ``timings["frames_cpu_s"]`` (CPU of this process)."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        w, c = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - w, time.process_time() - c)

    def add(self, name: str, wall: float, cpu: float) -> None:
        self.timings[f"{name}_s"] = self.timings.get(f"{name}_s", 0.0) + wall
        self.timings[f"{name}_cpu_s"] = self.timings.get(f"{name}_cpu_s", 0.0) + cpu


def _trial(scene, library, name, cand, idx, mode, config, client, on_trial=None) -> tuple:
    """(success (n,) bool, reason (n,) str, lift (n,) float64) of trials on rows ``idx``."""
    kw = {}
    if not get_end_effector(name).is_suction:
        kw = {"widths": cand.widths[idx], "depths": cand.depths[idx]}
    res = simulate_grasps(scene, library, name, cand.poses[idx], mode=mode, config=config,
                          client=client, target_ids=cand.instance_ids[idx], on_trial=on_trial,
                          **kw)
    return res.success, res.reason, res.lift


def _trial_plan(
    name: str, result: AnalyticResult, config: Config, max_trials: int | None,
    rng: np.random.Generator | None,
) -> list[tuple[str, str, np.ndarray]]:
    """The dynamics runs of one end effector: (stage, mode, candidate rows to simulate).

    ``stages/dynamics`` (whole pile) on the method's analytic passes, with ``config.ablations``
    also on the ablations' passes; ``stages/dynamics_single`` (ablations) on the method's
    passes. ``max_trials`` (benchmarks only): at most this many rows per run, drawn uniformly
    without replacement from ``rng``; the rows left out stay −1 (not evaluated).
    """
    kind = get_end_effector(name).kind
    passed = result.passed
    todo = passed.copy()
    if config.ablations:  # the ablation's analytic passes open clutter trials too
        for row, names in st.variant_stages(kind).items():
            if names[2] == st.DYNAMICS and row != "method":
                todo |= st.passed(result.stages, names[:2])
    runs = [(st.DYNAMICS, "clutter", np.flatnonzero(todo))]
    if config.ablations:
        runs.append((st.DYNAMICS_SINGLE, "single", np.flatnonzero(passed)))
    if max_trials is not None and rng is not None:
        runs = [(stage, mode, idx if len(idx) <= max_trials else
                 np.sort(rng.choice(idx, int(max_trials), replace=False)))
                for stage, mode, idx in runs]
    return runs


def _dynamics(
    scene: Scene, library: ObjectLibrary, name: str, result: AnalyticResult, config: Config,
    client: int | None, plan: list[tuple[str, str, np.ndarray]],
    on_trial: Callable[[], None] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, dict[str, np.ndarray]], dict[str, float]]:
    """Dynamics verdicts (stage name -> (M,) int8) and diagnostics for one end effector.

    The rows of each run are simulated ``config.chunk_size`` at a time (a trial depends only on
    the scene and its candidate, so the verdicts are those of one call)."""
    m = len(result.candidates)
    size = max(1, int(config.chunk_size))
    stages, diag, secs = {}, {}, {}
    for stage, mode, idx in plan:
        verdict = np.full(m, -1, np.int8)
        reason = np.full(m, "", dtype="<U12")
        lift = np.full(m, np.nan)
        t = time.perf_counter()
        for start in range(0, len(idx), size):
            rows = idx[start:start + size]
            ok, why, up = _trial(scene, library, name, result.candidates, rows, mode, config,
                                 client, on_trial)
            verdict[rows] = ok.astype(np.int8)
            reason[rows] = why
            lift[rows] = up
        secs[stage] = time.perf_counter() - t
        stages[stage] = verdict
        diag[stage] = {"reason": reason, "lift": lift}
    return stages, diag, secs


def _effector_record(name, result: AnalyticResult, stages, diag) -> EffectorRecord:
    cand = result.candidates
    ee = get_end_effector(name)
    m = len(cand)
    cands = {
        "poses": np.asarray(cand.poses, np.float64).reshape(m, 4, 4),
        "instance_ids": np.asarray(cand.instance_ids, np.int32).reshape(m),
        "points": np.asarray(cand.points, np.float64).reshape(m, 3),
        "normals": np.asarray(cand.normals, np.float64).reshape(m, 3),
        "widths": np.zeros(m) if ee.is_suction else np.asarray(cand.widths, np.float64),
        "depths": np.zeros(m) if ee.is_suction else np.asarray(cand.depths, np.float64),
    }
    if not ee.is_suction:
        cands["angles"] = np.asarray(cand.angles, np.float64).reshape(m)
    all_stages = {k: np.asarray(v, np.int8).reshape(m) for k, v in result.stages.items()}
    all_stages.update(stages)
    label = st.label(ee.kind, all_stages)
    extra = {}
    if result.seal_reason is not None:
        extra["seal_reason"] = np.asarray(result.seal_reason, np.int8).reshape(m)
    return EffectorRecord(
        kind=ee.kind, candidates=cands, stages=all_stages, label=label,
        dynamics=diag[st.DYNAMICS], dynamics_single=diag.get(st.DYNAMICS_SINGLE, {}),
        extra=extra,
    )


def process_scene(
    scene_id: int, config: Config, library: ObjectLibrary, client: int | None = None,
    on_trial: Callable[[], None] | None = None, out: str | Path | None = None,
    on_plan: Callable[[int], None] | None = None, max_trials: int | None = None,
) -> SceneRecord:
    """Generate one scene and all its labels (see the module docstring).

    ``client``: a pybullet client to reuse for settling and dynamics (one per worker process);
    frames use the renderer's own per-process client. ``on_trial``: called after each dynamics
    trial; ``on_plan(n)``: called once, after the analytic stage, with the number of trials the
    scene will run (progress bars with a total).

    ``out``: the scene file to write, streamed (:class:`~simmees.datasets.format.SceneWriter`):
    each frame goes to the file as it is rendered and the labels at the end, so memory does not
    grow with the frames; the file is complete only once everything is in it. The returned
    record then holds no frame images (only the per-frame cameras, lights and boxes, as
    ``read_scene(path, frames=False)``). Without ``out`` the record holds everything and
    nothing is written (:func:`~simmees.datasets.format.write_scene` writes the same file).

    ``max_trials`` (benchmarks, not a config setting: it changes the labels): at most this
    many trials per end effector and dynamics stage, drawn uniformly from the analytic passes
    (``scene_rng(seed, scene_id, "dynamics")``); ``meta["max_trials"]`` records it.
    """
    with contextlib.ExitStack() as stack:
        writer = None
        if out is not None:
            writer = stack.enter_context(SceneWriter(out))
        return _process_scene(scene_id, config, library, client, on_trial, writer, on_plan,
                              max_trials)


def _process_scene(
    scene_id: int, config: Config, library: ObjectLibrary, client: int | None,
    on_trial: Callable[[], None] | None, writer: SceneWriter | None,
    on_plan: Callable[[int], None] | None, max_trials: int | None,
) -> SceneRecord:
    seed = int(config.seed)
    clock = _Clock()
    with clock("scene"):
        scene = generate_scene(library, scene_id, seed, config, client=client)

    with clock("frames"):
        frames = render_frames(scene, library, config, scene_rng(seed, scene_id, "frames"),
                               sink=None if writer is None else writer.write_frame)

    with clock("cloud"):
        points, normals, ids = fused_object_cloud(scene, library, config)

    records: dict[str, EffectorRecord] = {}
    with clock("analytic"):
        if scene.num_instances:
            geometry = SceneGeometry.from_scene(scene, library)
            analytic = analyze_scene(geometry, points, normals, ids, config.end_effectors,
                                     config, scene_rng(seed, scene_id, "candidates"),
                                     timings=lambda n, w, c: clock.add(f"analytic/{n}", w, c))
        else:
            analytic = {}
    trial_rng = None if max_trials is None else scene_rng(seed, scene_id, "dynamics")
    plans = {name: _trial_plan(name, analytic[name], config, max_trials, trial_rng)
             for name in config.end_effectors if name in analytic}
    trials = {name: {stage: len(idx) for stage, _, idx in plan} for name, plan in plans.items()}
    if on_plan is not None:
        on_plan(sum(sum(t.values()) for t in trials.values()))
    clock.timings["dynamics_s"] = clock.timings["dynamics_cpu_s"] = 0.0
    for name in config.end_effectors:
        if name not in analytic:  # an empty scene: no candidates
            continue
        with clock("dynamics"), clock(f"dynamics/{name}"):
            stages, diag, _ = _dynamics(scene, library, name, analytic[name], config, client,
                                        plans[name], on_trial)
        records[name] = _effector_record(name, analytic[name], stages, diag)
    if not scene.num_instances:
        records = {name: _empty_effector(name, config.ablations) for name in config.end_effectors}
    arrays = frames.arrays()
    arrays["light_color"] = np.array(frames.light_color, dtype=str).reshape(len(frames))
    meta = {
        "settle_time": scene.settle_time, "removed": scene.removed,
        "scene_config": scene.scene_config, "renderer": frames.renderer,
        "trials": trials, "timings": clock.timings,
    }
    if max_trials is not None:
        meta["max_trials"] = int(max_trials)
    record = SceneRecord(
        scene_id=int(scene_id), seed=seed, config_hash=config_hash(config),
        library_fingerprint=library.fingerprint, instances=instance_arrays(scene),
        frames=arrays,
        cloud={"points": points.astype(np.float32), "normals": normals.astype(np.float32),
               "instance_ids": ids.astype(np.int32)},
        end_effectors=records, meta=meta, package_version=__version__,
    )
    if writer is not None:
        w, c = time.perf_counter(), time.process_time()
        writer.put_group("scene", record.instances)
        writer.put_group("frames", record.frames)
        writer.put_group("cloud", record.cloud)
        for name, ee in record.end_effectors.items():
            writer.put_effector(name, ee)
        # the labels' write (frames were written as rendered, inside frames_s); the final
        # flush and rename come after the meta is stored and are not in it
        clock.add("write", time.perf_counter() - w, time.process_time() - c)
        writer.finish(
            scene_id=record.scene_id, seed=record.seed, config_hash=record.config_hash,
            library_fingerprint=record.library_fingerprint, meta=record.meta,
            end_effectors=list(record.end_effectors), package_version=record.package_version)
    return record


def _empty_effector(name: str, ablations: bool) -> EffectorRecord:
    ee = get_end_effector(name)
    z = np.zeros(0)
    cands = {"poses": np.zeros((0, 4, 4)), "instance_ids": np.zeros(0, np.int32),
             "points": np.zeros((0, 3)), "normals": np.zeros((0, 3)), "widths": z, "depths": z}
    if not ee.is_suction:
        cands["angles"] = z
    names = st.stored_stages(ee.kind, ablations)
    diag = {"reason": np.zeros(0, "<U12"), "lift": z}
    return EffectorRecord(
        kind=ee.kind, candidates=cands, stages={n: np.zeros(0, np.int8) for n in names},
        label=np.zeros(0, np.int8), dynamics=dict(diag),
        dynamics_single=dict(diag) if ablations else {},
        extra={"seal_reason": np.zeros(0, np.int8)} if ee.is_suction else {},
    )


def scene_summary(record: SceneRecord) -> dict:
    """The per-scene entry of the manifest (JSON-able)."""
    return {
        "status": "complete",
        "file": f"scenes/{scene_filename(record.scene_id)}",
        "num_instances": record.num_instances,
        "num_frames": record.num_frames,
        "candidates": {n: len(e) for n, e in record.end_effectors.items()},
        "positives": {n: int((e.label == 1).sum()) for n, e in record.end_effectors.items()},
        "seconds": round(float(sum(record.meta.get("timings", {}).get(k, 0.0)
                                   for k in STAGE_TIMINGS)), 3),
        "trials": int(sum(sum(t.values()) for t in record.meta.get("trials", {}).values())),
    }


