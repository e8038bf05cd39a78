"""Issue 15: broken files, bad submissions, interrupted or doubled runs and CLI misuse end in
one line naming the file or setting, and nothing on disk is lost."""

from __future__ import annotations

import argparse
import errno
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from simmees.cli import build_parser, main
from simmees.datasets.format import scene_filename

REPO = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


@pytest.fixture()
def data_copy(tiny_dataset, tmp_path) -> Path:
    """A private copy of the tiny dataset (tests corrupt it)."""
    out = tmp_path / "data"
    shutil.copytree(tiny_dataset, out)
    return out


def _corrupt_heap(path: Path) -> None:
    """Break the global heap that holds the file's string attributes (the file still opens)."""
    raw = bytearray(path.read_bytes())
    at = raw.find(b"GCOL")
    assert at >= 0
    raw[at:at + 4] = b"XXXX"
    path.write_bytes(bytes(raw))


def _truncate(path: Path) -> None:
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])


def _drop_rgb(path: Path) -> None:
    import h5py

    with h5py.File(path, "r+") as f:
        del f["frames/rgb"]


# --- scene files --------------------------------------------------------------------------------
@pytest.mark.parametrize("damage", [_truncate, _drop_rgb])
def test_dataset_read_error_names_the_file(data_copy, damage):
    from simmees.datasets import SceneFileError, SimMEESFrames

    path = data_copy / "scenes" / scene_filename(0)
    damage(path)
    ds = SimMEESFrames(data_copy, "train", keys=("rgb", "depth"))
    with pytest.raises(SceneFileError, match=str(path)) as info:
        ds[0]
    assert "simmees verify" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(IndexError):  # a bad index is still the sequence protocol's IndexError
        ds[len(ds)]


def test_transform_errors_are_not_blamed_on_the_file(tiny_dataset):
    from simmees.datasets import SimMEESFrames

    def bad(sample, rng):
        raise KeyError("my_key")

    ds = SimMEESFrames(tiny_dataset, "train", keys=("K",), transforms=bad)
    with pytest.raises(KeyError, match="my_key"):
        ds[0]


def test_verify_reports_heap_corruption_and_bad_json(data_copy, capsys):
    import h5py

    _corrupt_heap(data_copy / "scenes" / scene_filename(0))
    with h5py.File(data_copy / "scenes" / scene_filename(1), "r+") as f:
        f.attrs["meta"] = "{not json"
    assert main(["verify", str(data_copy)]) == 1
    out = capsys.readouterr().out
    problems = [line for line in out.splitlines() if line.startswith("PROBLEM")]
    assert any(scene_filename(0) in p and "unreadable" in p for p in problems), out
    assert any(scene_filename(1) in p and "not valid JSON" in p for p in problems), out
    assert "1/3 scenes OK" in out


def test_manifest_frame_count_disagreeing_with_the_file(data_copy, capsys):
    from simmees.datasets import SceneFileError, SimMEESFrames

    man = json.loads((data_copy / "manifest.json").read_text())
    man["scenes"]["0"]["num_frames"] += 1
    (data_copy / "manifest.json").write_text(json.dumps(man))
    assert main(["verify", str(data_copy)]) == 1
    out = capsys.readouterr().out
    assert f"PROBLEM {scene_filename(0)}: the manifest says 3 frames, the file holds 2" in out
    ds = SimMEESFrames(data_copy, "train", keys=("rgb",))
    with pytest.raises(SceneFileError, match=scene_filename(0)):
        ds[2]  # scene 0's third frame: listed by the manifest, absent from the file


def test_evaluate_on_a_corrupted_scene_is_one_line(data_copy, tmp_path, capsys):
    from simmees.eval.submission import write_frame

    test_scene = int((data_copy / "splits" / "test.txt").read_text().split()[0])
    _corrupt_heap(data_copy / "scenes" / scene_filename(test_scene))
    pred = tmp_path / "pred"
    row = np.zeros((1, 8))
    row[0, 0], row[0, 1] = 1.0, 1.0
    write_frame(pred, "suction_15mm", test_scene, 0, row)
    rc = main(["-q", "evaluate", str(pred), "--data", str(data_copy), "--out",
               str(tmp_path / "res.json"), "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2
    assert scene_filename(test_scene) in err and "simmees verify" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_empty_split_warns(tiny_dataset, caplog):
    from simmees.datasets import SimMEESFrames

    assert (tiny_dataset / "splits" / "val.txt").read_text().split() == []
    with caplog.at_level(logging.WARNING, logger="simmees"):
        ds = SimMEESFrames(tiny_dataset, "val")
    assert len(ds) == 0
    assert any("has no frames" in r.getMessage() for r in caplog.records)


# --- submissions ----------------------------------------------------------------------------
def test_bad_submission_files_are_named_problems(tiny_dataset, tmp_path):
    from simmees.eval.submission import MAX_ROWS_PER_FRAME, check_submission, frame_path

    pred = tmp_path / "pred"
    cases = {}

    def place(ee: str, scene: int, frame: int) -> Path:
        p = frame_path(pred, ee, scene, frame)
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    p = place("fetch", 0, 0)
    p.write_bytes(b"")
    cases[p] = "empty file"
    p = place("fetch", 0, 1)
    with open(p, "wb") as fh:
        np.savez(fh, rows=np.zeros((1, 17)))
    cases[p] = ".npz archive"
    p = place("suction_15mm", 0, 0)
    os.mkfifo(p)
    cases[p] = "not a regular file"
    outside = tmp_path / "outside.npy"
    np.save(outside, np.zeros((1, 8)))
    p = place("suction_15mm", 0, 1)
    p.symlink_to(outside)
    cases[p] = "links outside the submission folder"
    p = place("suction_25mm", 0, 0)
    np.save(p, np.zeros((2, 8), np.complex128))
    cases[p] = "not real numbers"
    p = place("robotiq_2f140", 0, 0)
    np.lib.format.open_memmap(p, mode="w+", dtype=np.float64,
                              shape=(MAX_ROWS_PER_FRAME + 1, 17))  # sparse: no 4 GB written
    cases[p] = f"at most {MAX_ROWS_PER_FRAME} per frame"

    t = time.perf_counter()
    rep = check_submission(pred, tiny_dataset)  # must not block on the FIFO
    assert time.perf_counter() - t < 30
    checked = 0
    for path, words in cases.items():
        hits = [p for p in rep.problems if p.startswith(str(path))]
        assert len(hits) == 1 and words in hits[0], (path, rep.problems)
        checked += 1
    assert checked == 6 and len(rep.problems) == 6, rep.problems


def test_load_frame_refuses_a_symlink_out_of_the_submission(tmp_path):
    from simmees.eval.submission import SubmissionError, frame_path, load_frame

    outside = tmp_path / "secret.npy"
    np.save(outside, np.zeros((1, 8)))
    p = frame_path(tmp_path / "pred", "suction_15mm", 0, 0)
    p.parent.mkdir(parents=True)
    p.symlink_to(outside)
    with pytest.raises(SubmissionError, match="links outside"):
        load_frame(tmp_path / "pred", "suction_15mm", 0, 0)


# --- runs -----------------------------------------------------------------------------------
def _tiny_args(tiny_dataset: Path, out: Path, scenes: int = 3) -> list[str]:
    return ["-q", "generate", "--config", str(tiny_dataset.parent / "tiny.toml"), "--out",
            str(out), "--scenes", str(scenes), "--workers", "1"]


def _start_two_worker_run(tiny_dataset: Path, out: Path, **popen: Any) -> subprocess.Popen:
    """``simmees generate`` with 2 workers in its own process group (so Ctrl-C can be sent as a
    terminal sends it: to the driver and its pool), returned once its first scene file exists."""
    args = _tiny_args(tiny_dataset, out)
    args[args.index("--workers") + 1] = "2"
    proc = subprocess.Popen([sys.executable, "-m", "simmees", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(), cwd=out.parent,
                            start_new_session=True, **popen)
    first = out / "scenes" / scene_filename(0)
    deadline = time.time() + 180
    while not first.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    if not first.exists():
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
        pytest.fail(f"the first scene never appeared:\n{stderr}")
    return proc


def _assert_interrupted(proc: subprocess.Popen, stderr: str, out: Path) -> None:
    """The run ended as Ctrl-C should end it: 130, one line saying so, its lock released and
    the temp files of the scenes in flight removed."""
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "simmees generate: interrupted; rerun to resume"
    assert not (out / ".manifest.json.lock").exists()
    assert not list((out / "scenes").glob("*.tmp*"))


def test_second_run_refused_then_ctrl_c_is_one_line(tiny_dataset, tmp_path, capsys):
    """Ctrl-C as a terminal sends it (to the process group: the driver and its pool)."""
    out = tmp_path / "run"
    proc = _start_two_worker_run(tiny_dataset, out)
    try:
        assert (out / ".manifest.json.lock").exists()
        args = _tiny_args(tiny_dataset, out)
        args[args.index("--workers") + 1] = "2"
        assert main(args) == 2  # the same command again, while the first runs
        err = capsys.readouterr().err
        assert f"pid {proc.pid}" in err and "another simmees run" in err
    finally:
        t = time.perf_counter()
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    assert time.perf_counter() - t < 30  # the scenes in flight were stopped, not awaited
    _assert_interrupted(proc, stderr, out)
    assert "Traceback" not in stderr
    assert "pybullet build time" not in stderr + stdout  # pybullet's C prints are silenced
    assert "EGL device" not in stderr + stdout


def test_ctrl_c_that_only_the_workers_see_is_still_an_interrupt(tiny_dataset, tmp_path):
    """Regression (a CI run): Ctrl-C reaches the whole process group, the pool workers exit on
    it at once, and the pool can report them dead (``BrokenProcessPool`` on the scenes in
    flight) before the driver's own ``KeyboardInterrupt`` arrives — the run then ended with
    those scenes "failed" and exit 1. Here the driver ignores SIGINT altogether, the worst case
    of that race: the run must still end as interrupted (130), with nothing marked failed."""
    out = tmp_path / "run"
    proc = _start_two_worker_run(
        tiny_dataset, out, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    _assert_interrupted(proc, stderr, out)
    assert "failed" not in stderr


def test_run_lock_takes_over_dead_runs_and_is_per_manifest(tmp_path):
    import socket

    from simmees.generation.run.errors import GenerateError
    from simmees.generation.run.folder import lock_name, run_lock

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = tmp_path / lock_name("manifest.json")
    lock.write_text(f"{socket.gethostname()} {dead.pid}\n")
    with run_lock(tmp_path, "manifest.json"):
        assert lock.read_text().split()[1] == str(os.getpid())
        # shards lock their own manifests: two shards run at once into one folder
        with run_lock(tmp_path, "manifest.shard-0-of-2.json"), \
                run_lock(tmp_path, "manifest.shard-1-of-2.json"):
            pass
    assert not lock.exists()
    lock.write_text(f"{socket.gethostname()} {os.getppid()}\n")  # a live process
    with pytest.raises(GenerateError, match="another simmees run"):
        with run_lock(tmp_path, "manifest.json"):
            pass
    assert lock.exists()  # someone else's lock is left alone


def _canned_scenes(monkeypatch, tiny_dataset: Path, full_at: int | None = None) -> list[int]:
    """Make the in-process worker serve the tiny dataset's scenes (no compute) and, from scene
    ``full_at`` on, fail the write with ENOSPC half-way through (a temp file exists)."""
    from simmees.datasets import format as fmt
    from simmees.datasets.format import read_scene
    from simmees.generation.run import worker

    calls: list[int] = []

    def process_scene(sid, cfg, lib, client=None, on_trial=None, out=None, on_plan=None):
        calls.append(sid)
        record = read_scene(tiny_dataset / "scenes" / scene_filename(sid))
        if out is not None:  # the worker streams into its scene file: write it as it would
            write_scene(out, record)
        return record

    real_write, real_put_all = fmt.write_scene, fmt._put_all

    def write_scene(path, record):
        if full_at is None or record.scene_id < full_at:
            return real_write(path, record)

        def no_space(group, arrays):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        monkeypatch.setattr(fmt, "_put_all", no_space)
        try:
            return real_write(path, record)
        finally:
            monkeypatch.setattr(fmt, "_put_all", real_put_all)

    monkeypatch.setattr(worker, "process_scene", process_scene)
    return calls


def test_full_disk_stops_the_run(tiny_dataset, tmp_path, monkeypatch, capsys):
    out = tmp_path / "full"
    calls = _canned_scenes(monkeypatch, tiny_dataset, full_at=1)
    assert main(_tiny_args(tiny_dataset, out)) == 2
    err = capsys.readouterr().err
    assert calls == [0, 1]  # scene 2 was never computed
    assert "cannot write scene 1" in err and "free space and rerun" in err
    assert len(err.strip().splitlines()) == 1
    assert (out / "scenes" / scene_filename(0)).exists()  # written before the disk filled
    assert not (out / "scenes" / scene_filename(1)).exists()
    assert not list((out / "scenes").glob("*.tmp*"))
    assert not (out / ".manifest.json.lock").exists()
    # space freed: the same command finishes the run without redoing scene 0
    calls = _canned_scenes(monkeypatch, tiny_dataset)
    assert main(_tiny_args(tiny_dataset, out)) == 0
    assert calls == [1, 2]


def test_unwritable_splits_is_one_line(tiny_dataset, tmp_path, monkeypatch, capsys):
    out = tmp_path / "nosplits"
    out.mkdir()
    (out / "splits").write_text("a file where the splits folder goes")
    _canned_scenes(monkeypatch, tiny_dataset)
    assert main(_tiny_args(tiny_dataset, out)) == 2
    err = capsys.readouterr().err
    assert f"cannot write {out / 'splits'}" in err and len(err.strip().splitlines()) == 1


def test_unwritable_root_is_one_line(tiny_dataset, tmp_path, monkeypatch, capsys):
    out = tmp_path / "readonly"
    out.mkdir()
    real_open = os.open

    def refuse(path, flags, *a, **k):
        if str(path).startswith(str(out)) and flags & os.O_CREAT:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_open(path, flags, *a, **k)

    monkeypatch.setattr(os, "open", refuse)
    assert main(_tiny_args(tiny_dataset, out)) == 2
    err = capsys.readouterr().err
    assert f"cannot write to output folder {out}" in err and "Permission denied" in err


# --- CLI hygiene --------------------------------------------------------------------------------
def test_python_m_simmees_and_a_closed_pipe():
    from simmees import __version__

    res = subprocess.run([sys.executable, "-m", "simmees", "--version"], capture_output=True,
                         text=True, env=_env(), timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == f"simmees {__version__}"
    proc = subprocess.Popen([sys.executable, "-m", "simmees", "objects", "list"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env())
    assert proc.stdout.readline().startswith(b"ObjectLibrary(")  # `| head -1`
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "BrokenPipeError" not in err and "Traceback" not in err
    assert proc.returncode == 141


def test_objects_list_unknown_category(capsys):
    assert main(["objects", "list", "--category", "nope"]) == 2
    err = capsys.readouterr().err
    assert "no category 'nope'" in err and "mug" in err


def test_verify_on_unmerged_shards_names_merge(tmp_path, capsys):
    (tmp_path / "manifest.shard-0-of-2.json").write_text("{}")
    assert main(["verify", str(tmp_path)]) == 2
    assert f"simmees merge {tmp_path}" in capsys.readouterr().err


def test_every_option_has_help():
    def walk(parser: argparse.ArgumentParser, path: str):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from walk(sub, f"{path} {name}")
            elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                yield f"{path} {action.option_strings[:1] or action.dest}", action.help

    options = list(walk(build_parser(), "simmees"))
    assert len(options) > 50
    missing = [name for name, text in options if not text]
    assert not missing, missing


def test_verbose_is_simmees_debug_only():
    before = {n: logging.getLogger(n).level for n in ("simmees", "trimesh", "")}
    try:
        assert main(["-v", "config", "--preset", "demo"]) == 0
        assert logging.getLogger("simmees.generation").getEffectiveLevel() == logging.DEBUG
        assert logging.getLogger("trimesh").getEffectiveLevel() >= logging.WARNING
        assert logging.getLogger("h5py").getEffectiveLevel() >= logging.WARNING
    finally:
        for name, level in before.items():
            logging.getLogger(name).setLevel(level)


# --- user end effectors -------------------------------------------------------------------------
MY_GRIPPER = """name = "my_gripper"
kind = "parallel_jaw"
mass = 0.8
max_width = 0.085
finger_depth = 0.045
finger_thickness = 0.012
finger_height = 0.02
pad_length = 0.035
pad_height = 0.02
pad_thickness = 0.002
palm_depth = 0.06
palm_width = 0.1
palm_height = 0.06
closing_force = 40.0
closing_force_range = [5.0, 40.0]
"""


def test_spec_without_mass_names_the_file_and_the_field(tmp_path, capsys):
    spec = tmp_path / "gripper.toml"
    spec.write_text(MY_GRIPPER.replace("mass = 0.8\n", ""))
    assert main(["generate", "--out", str(tmp_path / "x"), "--end-effectors", str(spec)]) == 2
    err = capsys.readouterr().err
    assert str(spec) in err and "lacks required setting(s) mass" in err
    assert "TypeError" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_user_gripper_generate_dataset_evaluate(tmp_path, capsys):
    """A spec file in the config works through generate, the scene file, the Datasets, a
    baseline and the evaluator, which rebuilds it from the manifest (not the file)."""
    from tiny_config import tiny_toml

    from simmees.datasets import SimGraspDataset
    from simmees.datasets.manifest import read_manifest

    work = tmp_path / "cfg"
    work.mkdir()
    (work / "my_gripper.toml").write_text(MY_GRIPPER)
    cfg = work / "tiny.toml"
    cfg.write_text('end_effectors = ["fetch", "my_gripper.toml"]\n'
                   + tiny_toml(max_objects=1, frames=1))
    out = tmp_path / "data"
    assert main(["-q", "generate", "--config", str(cfg), "--out", str(out), "--scenes", "1",
                 "--workers", "1"]) == 0
    capsys.readouterr()
    man = read_manifest(out)
    assert man["end_effectors"] == ["fetch", "my_gripper"]
    assert man["config"]["end_effector_specs"]["my_gripper"]["max_width"] == 0.085
    ds = SimGraspDataset(out, "train", end_effector="my_gripper", num_points=256)
    assert len(ds) == 1 and ds[0]["grasp_poses"].shape[1:] == (4, 4)
    (work / "my_gripper.toml").unlink()  # the evaluator needs only the dataset
    pred = tmp_path / "pred"
    assert main(["baseline", "heuristic", "--data", str(out), "--out", str(pred), "--split",
                 "all", "--end-effectors", "my_gripper"]) == 0
    assert main(["-q", "evaluate", str(pred), "--data", str(out), "--split", "all", "--out",
                 str(tmp_path / "res.json"), "--workers", "1"]) == 0
    res = json.loads((tmp_path / "res.json").read_text())
    assert res["end_effectors"] == ["my_gripper"] and res["frames_evaluated"] == 1
    assert all(r["end_effector"] == "my_gripper" for r in res["frames"])
    # the same config again resumes: the spec's content is part of the config hash
    (work / "my_gripper.toml").write_text(MY_GRIPPER)
    assert main(["-q", "generate", "--config", str(cfg), "--out", str(out), "--scenes", "1",
                 "--workers", "1"]) == 0
    assert "1 already done" in capsys.readouterr().out


def test_a_mesh_over_the_face_cap_is_refused_naming_file_and_cap(tmp_path, capsys):
    import trimesh

    from simmees.assets import ObjectLibrary
    from simmees.assets.importer import MAX_FACES, MeshImportError

    src = tmp_path / "scans"
    src.mkdir()
    huge = trimesh.creation.icosphere(subdivisions=7, radius=0.05)  # 327 680 faces
    assert len(huge.faces) > MAX_FACES
    huge.export(src / "scan.ply")
    trimesh.creation.box((0.05, 0.04, 0.03)).export(src / "block.stl")
    t = time.perf_counter()
    assert main(["objects", "import", str(src), str(tmp_path / "lib")]) == 0
    assert time.perf_counter() - t < 60
    out = capsys.readouterr().out
    assert f"skipped {src / 'scan.ply'}: {len(huge.faces)} triangles, more than MAX_FACES" in out
    assert "imported 1 meshes" in out
    with pytest.raises(MeshImportError, match="big_scan: 327680 triangles"):
        ObjectLibrary.from_meshes([huge], names=["big_scan"])


def test_user_gripper_meshes_are_recorded_by_hash(tmp_path):
    import trimesh

    from simmees.assets.end_effectors import (
        get_end_effector,
        register_specs,
        resolve_end_effectors,
    )

    trimesh.creation.box(bounds=[[-0.105, -0.05, -0.03], [-0.045, 0.05, 0.03]]).export(
        tmp_path / "palm.stl")
    finger = tmp_path / "finger.stl"
    trimesh.creation.box(bounds=[[-0.045, 0.0, -0.01], [0.0, 0.012, 0.01]]).export(finger)
    spec = tmp_path / "meshy.toml"
    spec.write_text(MY_GRIPPER.replace('"my_gripper"', '"meshy_gripper"')
                    + '[meshes]\npalm = "palm.stl"\nfinger = "finger.stl"\n')
    names, specs = resolve_end_effectors(["fetch", str(spec)])
    assert names == ["fetch", "meshy_gripper"]
    assert set(specs["meshy_gripper"]["mesh_sha256"]) == {"palm", "finger"}
    trimesh.creation.box(bounds=[[-0.045, 0.0, -0.01], [0.0, 0.02, 0.01]]).export(finger)
    with pytest.raises(ValueError, match=f"finger mesh {finger} changed"):
        register_specs(specs)
    _, specs = resolve_end_effectors([str(spec)])  # re-read: the new mesh is the spec's now
    register_specs(specs)
    assert get_end_effector("meshy_gripper").kind == "parallel_jaw"


def test_scenes_refuses_a_folder_another_scenes_run_is_writing(tmp_path, capsys):
    """`simmees scenes` holds a lock like `generate` (before: two runs raced on one folder)."""
    import socket

    from simmees.cli import main
    from simmees.generation.run.folder import lock_name

    out = tmp_path / "piles"
    out.mkdir()
    lock = out / lock_name("scenes.json")
    lock.write_text(f"{socket.gethostname()} {os.getppid()}\n")  # a live process holds it
    assert main(["-q", "scenes", "--out", str(out), "--scenes", "1"]) == 2
    err = capsys.readouterr().err
    assert "another simmees run" in err and str(lock) in err
    assert not list((out / "scenes").glob("scene_*.json"))  # nothing written beside it
    assert lock.exists()  # the other run's lock is left alone


def test_log_level_from_the_environment(monkeypatch, capsys):
    import logging

    from simmees.cli import configure_logging, main

    logger = logging.getLogger("simmees")
    old = logger.level
    try:
        monkeypatch.setenv("SIMMEES_LOG_LEVEL", "warning")
        configure_logging(verbose=True)
        assert logger.level == logging.WARNING
        monkeypatch.delenv("SIMMEES_LOG_LEVEL")
        configure_logging(verbose=False)
        assert logger.level == logging.INFO
        monkeypatch.setenv("SIMMEES_LOG_LEVEL", "LOUD")
        assert main(["objects", "list"]) == 2  # refused before the verb runs
        assert "SIMMEES_LOG_LEVEL='LOUD' is not a log level" in capsys.readouterr().err
    finally:
        logger.setLevel(old)
