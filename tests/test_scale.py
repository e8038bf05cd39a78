"""Paper scale (issue 13): chunked analytic verdicts equal the one-shot ones, the closing-region
count equals a dense reference, frames stream into the scene file (same file as the one-shot
writer, never complete before the end), and the analytic stage at the paper's candidate counts
on a 20-object pile stays under a memory cap."""

import json
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
import trimesh
from test_format import _record

from simmees.assets.end_effectors import get_end_effector
from simmees.config import Config, config_hash
from simmees.datasets.format import SceneWriter, read_scene, scene_file_status, write_scene
from simmees.generation.analytic.candidates import (
    grasp_candidates,
    sample_surface_points,
    suction_candidates,
)
from simmees.generation.analytic.collision import closing_region_counts
from simmees.generation.analytic.geometry import SceneGeometry
from simmees.generation.analytic.verdicts import analytic_verdicts

#: the CI memory cap of the analytic stage at the paper's counts (issue 13: 1.5 GB per worker
#: for the whole scene; the analytic stage alone must leave room for the frames and trials)
ANALYTIC_RSS_CAP_MIB = 1200


def _pile(k: int, seed: int = 0) -> list[trimesh.Trimesh]:
    """k primitives loosely piled in a 0.3 m square (static: overlaps are allowed)."""
    rng = np.random.default_rng(seed)
    meshes = []
    for i in range(k):
        kind = i % 3
        if kind == 0:
            m = trimesh.creation.box(rng.uniform(0.03, 0.07, 3))
        elif kind == 1:
            m = trimesh.creation.cylinder(rng.uniform(0.015, 0.03), rng.uniform(0.04, 0.08))
        else:
            m = trimesh.creation.icosphere(2, rng.uniform(0.02, 0.035))
        m.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        m.apply_translation([*rng.uniform(-0.15, 0.15, 2), 0.0])
        m.apply_translation([0, 0, -m.bounds[0, 2] + rng.uniform(0, 0.03)])
        meshes.append(m)
    return meshes


def _cloud(meshes, per_object: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    pts, nrm, ids = [], [], []
    for i, m in enumerate(meshes):
        p, f = trimesh.sample.sample_surface(m, per_object, seed=int(rng.integers(1 << 31)))
        pts.append(p)
        nrm.append(m.face_normals[f])
        ids.append(np.full(len(p), i + 1))
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(ids)


@pytest.fixture(scope="module")
def pile():
    meshes = _pile(4)
    geometry = SceneGeometry.from_meshes(meshes)
    pts, nrm, ids = _cloud(meshes, 400)
    return geometry, pts, nrm, ids


def test_closing_region_equals_dense_reference(pile):
    geometry, pts, nrm, ids = pile
    ee = get_end_effector("robotiq_2f140")
    rng = np.random.default_rng(1)
    c = grasp_candidates(sample_surface_points(pts, nrm, ids, 6, 0.015, rng), ee, 6, 3, rng)
    got = closing_region_counts(geometry, ee, c.poses, c.instance_ids, c.widths, c.depths)
    s = ee.spec
    want = np.zeros(len(c), np.int64)
    for i in range(len(c)):  # every sample of the target, one pose at a time
        rel = geometry.surface_points(int(c.instance_ids[i])) - c.poses[i, :3, 3]
        ax = c.poses[i, :3, :3]
        lx = rel[:, 0] * ax[0, 0] + rel[:, 1] * ax[1, 0] + rel[:, 2] * ax[2, 0]
        ly = rel[:, 0] * ax[0, 1] + rel[:, 1] * ax[1, 1] + rel[:, 2] * ax[2, 1]
        lz = rel[:, 0] * ax[0, 2] + rel[:, 1] * ax[1, 2] + rel[:, 2] * ax[2, 2]
        want[i] = np.sum((np.abs(lx - (c.depths[i] - s.pad_length / 2)) <= s.pad_length / 2)
                         & (np.abs(ly) <= c.widths[i] / 2) & (np.abs(lz) <= s.pad_height / 2))
    assert want.max() >= 10  # some candidates really hold the target
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", ["fetch", "suction_25mm"])
def test_chunked_verdicts_equal_one_shot(pile, name):
    geometry, pts, nrm, ids = pile
    ee = get_end_effector(name)
    cfg = Config()
    rng = np.random.default_rng(2)
    surf = sample_surface_points(pts, nrm, ids, 40 if ee.is_suction else 8, 0.015, rng)
    c = suction_candidates(surf, ee) if ee.is_suction else grasp_candidates(surf, ee, 6, 2, rng)
    kw = dict(poses=c.poses, points=c.points, normals=c.normals, targets=c.instance_ids,
              ablations=True)
    if not ee.is_suction:
        kw.update(widths=c.widths, depths=c.depths)
    runs = [analytic_verdicts(geometry, ee, cfg, chunk_size=size, **kw)
            for size in (len(c), 1000, 7, 1)]
    one = runs[0]
    assert any(v.min() == 0 and v.max() == 1 for v in one.stages.values())  # both verdicts
    for other in runs[1:]:
        assert set(other.stages) == set(one.stages)
        for stage, v in one.stages.items():
            np.testing.assert_array_equal(other.stages[stage], v, err_msg=stage)
        if ee.is_suction:
            np.testing.assert_array_equal(other.seal_reason, one.seal_reason)


def test_chunk_size_is_not_in_the_config_hash():
    a, b = Config(), Config()
    b.chunk_size = 17
    assert config_hash(a) == config_hash(b)


def _layout(path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = (obj.shape, obj.dtype.str, obj.chunks, obj.compression,
                             obj.fletcher32, obj[()].tobytes())
        f.visititems(visit)
        out["attrs"] = {k: f.attrs[k] for k in f.attrs}
    return out


def test_scene_writer_streams_the_same_file(tmp_path):
    rec = _record(4, f=3)
    one = write_scene(tmp_path / "one.h5", rec)
    path = tmp_path / "streamed.h5"
    images = ("rgb", "depth", "instance_mask", "semantic_mask")
    with SceneWriter(path) as w:
        for i in range(3):
            w.write_frame(i, 3, {k: rec.frames[k][i] for k in images})
            assert scene_file_status(w.tmp) == "incomplete"  # mid-write: never complete
            assert not path.exists()
        w.put_group("frames", {k: v for k, v in rec.frames.items() if k not in images})
        w.put_group("scene", rec.instances)
        w.put_group("cloud", rec.cloud)
        for name, ee in rec.end_effectors.items():
            w.put_effector(name, ee)
        w.finish(scene_id=rec.scene_id, seed=rec.seed, config_hash=rec.config_hash,
                 library_fingerprint=rec.library_fingerprint, meta=rec.meta,
                 end_effectors=list(rec.end_effectors), package_version=rec.package_version)
    assert scene_file_status(path) == "complete" and not w.tmp.exists()
    assert _layout(path) == _layout(one)
    back = read_scene(path)
    for k, v in rec.frames.items():
        np.testing.assert_array_equal(back.frames[k], v)


def test_scene_writer_failure_leaves_nothing(tmp_path):
    path = tmp_path / "s.h5"
    with pytest.raises(RuntimeError), SceneWriter(path) as w:
        w.write_frame(0, 2, {"rgb": np.zeros((4, 5, 3), np.uint8)})
        raise RuntimeError("killed mid-scene")
    assert not path.exists() and not w.tmp.exists()


def _two_object_config(end_effectors: list[str], frames: int) -> Config:
    """A scene of at most 2 objects with dynamics trials, tiny frames and few candidates (seed
    5: a scene with trials under the surface collision shapes; seed 3's piles changed)."""
    cfg = Config(seed=5)
    cfg.end_effectors = list(end_effectors)
    cfg.scene.max_objects = 2
    cfg.frames.frames_per_scene = frames
    cfg.frames.fused_views = 3
    cfg.frames.camera.width, cfg.frames.camera.height = 64, 48
    cfg.candidates.grasp_points_per_object = 4
    cfg.candidates.grasp_rotations = 4
    cfg.candidates.grasp_standoffs = 1
    return cfg


def test_streamed_scene_equals_one_shot(tmp_path, builtin_library):
    """process_scene(out=...) streams; the file is the one write_scene writes of the stacked
    record (frames included), bit for bit but the timings."""
    from simmees.generation.run.pipeline import process_scene

    cfg = _two_object_config(["fetch", "suction_15mm"], frames=2)
    cfg.candidates.suction_points_per_object = 4
    cfg.chunk_size = 3  # chunked analytic and dynamics
    streamed = tmp_path / "streamed.h5"
    rec = process_scene(0, cfg, builtin_library, out=streamed)
    assert rec.frames.get("rgb") is None and rec.num_frames == 2  # nothing stacked
    cfg.chunk_size = 4096
    full = process_scene(0, cfg, builtin_library)
    write_scene(tmp_path / "one.h5", full)
    a, b = _layout(streamed), _layout(tmp_path / "one.h5")
    for lay in (a, b):
        meta = json.loads(lay["attrs"].pop("meta"))
        meta.pop("timings")
        lay["attrs"]["meta"] = meta
    assert a == b
    assert sum(sum(t.values()) for t in rec.meta["trials"].values()) >= 2  # chunked trials ran


_MEMORY_CHILD = textwrap.dedent("""
    import json, os, resource, sys, time

    def peak_mib():
        # this process's own high-water mark: Linux carries ru_maxrss across fork + exec, so it
        # would report the parent's (pytest's) resident memory at the fork
        try:
            with open("/proc/self/status") as fh:
                for line in fh:
                    if line.startswith("VmHWM:"):
                        return int(line.split()[1]) / 1024
        except OSError:
            pass
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    sys.path.insert(0, {tests!r})
    import numpy as np
    from test_scale import _cloud, _pile
    from simmees.config import Config
    from simmees.generation.analytic.geometry import SceneGeometry
    from simmees.generation.analytic.verdicts import analyze_scene
    meshes = _pile(20, seed=5)
    # samples 4 mm apart (not 2): a quarter of the closing-region work, same candidate counts
    geometry = SceneGeometry.from_meshes(meshes, sample_spacing=0.004)
    pts, nrm, ids = _cloud(meshes, 3000, seed=5)
    cfg = Config()  # the paper's counts: 300 x 12 x 4 per object (grippers), 100 (cups)
    before = peak_mib()
    t = time.process_time()
    out = analyze_scene(geometry, pts, nrm, ids, None, cfg, np.random.default_rng(0))
    print(json.dumps({{"before": before, "cpu": time.process_time() - t,
                      "peak": peak_mib(),
                      "candidates": {{k: len(v.candidates) for k, v in out.items()}},
                      "passes": {{k: int(v.passed.sum()) for k, v in out.items()}}}}))
""")


def test_analytic_stage_at_paper_counts_fits_the_memory_cap(tmp_path):
    """20 objects, all four end effectors at the paper's candidate counts (288,000 poses per
    gripper), in a fresh process: its peak RSS stays under the cap."""
    from pathlib import Path

    code = _MEMORY_CHILD.format(tests=str(Path(__file__).parent))
    env = {"OMP_NUM_THREADS": "1", "SIMMEES_RAY_THREADS": "1", "PATH": "/usr/bin:/bin",
           "PYTHONPATH": ":".join(sys.path)}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    print(r)
    assert r["candidates"]["fetch"] == r["candidates"]["robotiq_2f140"] == 20 * 300 * 12 * 4
    assert r["candidates"]["suction_15mm"] == 20 * 100
    assert all(n > 0 for n in r["passes"].values())
    assert r["peak"] <= ANALYTIC_RSS_CAP_MIB, r


def test_trial_progress_totals_and_worker_reports():
    """The pool-wide trials bar: workers' plan / trial messages give done out of planned."""
    import queue

    from simmees.generation.run import worker
    from simmees.generation.run.local import TrialProgress, _trial_bar

    q: queue.Queue = queue.Queue()
    progress = TrialProgress(q, scenes=2)
    rep = worker._Reporter(q, 7)
    rep.plan(5)
    for _ in range(5):
        rep.trial()
    rep.flush()
    q.put(("plan", 8, 3))
    q.put(("trials", 8, 2))
    progress.close()
    assert progress.planned == {7: 5, 8: 3} and progress.done == {7: 5, 8: 2}
    assert progress.bar.total == 8 and progress.bar.n == 7
    with _trial_bar(True, 3) as (on_trial, on_plan):  # the in-process bar gets a total
        on_plan(4)
        on_trial()


def test_capped_dynamics_scene_is_written_and_verifies(tmp_path, builtin_library):
    """``max_trials`` (bench_paper_scene) leaves passes without a verdict on purpose; the
    write-time check accepts such a scene because its meta declares the cap (before: the
    benchmark's paper scene was refused at the end, 'analytic passes without a dynamics
    verdict'), and its untried passes stay unknown (-1), never failures."""
    import h5py

    from simmees import stages
    from simmees.datasets.schema import scene_problems
    from simmees.generation.run.pipeline import process_scene

    cfg = _two_object_config(["fetch"], frames=1)
    path = tmp_path / "capped.h5"
    rec = process_scene(0, cfg, builtin_library, out=path, max_trials=1)
    assert rec.meta["max_trials"] == 1
    with h5py.File(path) as f:
        assert f.attrs["complete"]
        st = {k: v[()] for k, v in f["end_effectors/fetch/stages"].items()}
        assert scene_problems(f, path.name)[0] == []
    dyn = st["dynamics"]
    assert (dyn != -1).sum() == 1  # one trial run
    passed = stages.passed(st, stages.analytic_stages("parallel_jaw"))
    assert passed.sum() > 1 and (dyn[passed] == -1).sum() == passed.sum() - 1
    label = rec.end_effectors["fetch"].label
    assert set(np.unique(label[passed & (dyn == -1)])) == {-1}  # unknown, not failure
