"""Scale-out of `simmees generate`: shards merged into one folder, the in-scene progress bar's
chunked trials, and the Ray backend — all must write the same arrays as a one-shot local run."""

import json

import h5py
import numpy as np
import pytest
from tiny_config import tiny_toml

from simmees.cli import main
from simmees.datasets.format import scene_filename
from simmees.datasets.manifest import read_manifest

pytestmark = pytest.mark.slow

TINY = tiny_toml(ablations=True, max_objects=2, frames=1, width=96, height=72,
                 grasp_points=2, suction_points=4, rotations=2)
SCENES = 3


def _arrays(path) -> tuple[dict, dict]:
    """Every dataset and every root attribute but the wall-clock timings of one scene file."""
    data, attrs = {}, {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda k, v: data.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset)
                     else None)
        for k, v in f.attrs.items():
            attrs[k] = v
    meta = json.loads(attrs.pop("meta"))
    meta.pop("timings")
    attrs["meta"] = meta
    return data, attrs


def assert_same_scenes(a, b, n=SCENES):
    for sid in range(n):
        da, aa = _arrays(a / "scenes" / scene_filename(sid))
        db, ab = _arrays(b / "scenes" / scene_filename(sid))
        assert aa == ab, sid
        assert set(da) == set(db), sid
        for key in da:
            assert np.array_equal(da[key], db[key], equal_nan=da[key].dtype.kind == "f"), key


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("shards")
    cfg = root / "tiny.toml"
    cfg.write_text(TINY)
    base = ["generate", "--config", str(cfg), "--scenes", str(SCENES), "--workers", "1"]
    one = root / "one"
    # in process with progress bars on (the per-trial bar path); the shards below run without
    assert main(base + ["--out", str(one)]) == 0
    return cfg, base, one, root


def test_two_shards_merge_equal_one_shot(runs, capsys):
    cfg, base, one, root = runs
    sharded = root / "sharded"
    for i in (1, 0):
        assert main(["-q"] + base + ["--out", str(sharded), "--shard-index", str(i),
                                     "--num-shards", "2"]) == 0
    shard1 = json.loads((sharded / "manifest.shard-1-of-2.json").read_text())
    assert sorted(shard1["scenes"]) == ["1"]  # ids with i % 2 == 1 only
    assert not (sharded / "manifest.json").exists()
    assert main(["merge", str(sharded)]) == 0
    assert f"{SCENES}/{SCENES} scenes complete" in capsys.readouterr().out
    assert main(["verify", str(sharded)]) == 0
    man, ref = read_manifest(sharded), read_manifest(one)
    assert man["config_hash"] == ref["config_hash"] and man["num_scenes"] == SCENES
    assert (sharded / "splits" / "train.txt").read_text() == (
        one / "splits" / "train.txt").read_text()
    assert_same_scenes(one, sharded)
    trials = 0
    for sid in range(SCENES):  # the chunked (progress-bar) path really split some batch
        with h5py.File(one / "scenes" / scene_filename(sid)) as f:
            trials = max([trials] + [int((g["stages/dynamics"][()] >= 0).sum())
                                     for g in f["end_effectors"].values()])
    assert trials >= 2


def test_missing_shard_and_bad_shard_options(runs, tmp_path, capsys):
    cfg, base, _, _ = runs
    out = tmp_path / "half"
    assert main(["-q"] + base + ["--out", str(out), "--shard-index", "2",
                                 "--num-shards", "3"]) == 0
    assert main(["merge", str(out)]) == 1
    text = capsys.readouterr().out
    assert "shard(s) 0, 1 of 3 have not run" in text
    assert main(base + ["--out", str(out), "--shard-index", "3", "--num-shards", "3"]) == 2
    assert main(base + ["--out", str(out), "--shard-index", "0"]) == 2
    assert "go together" in capsys.readouterr().err
    assert main(["merge", str(tmp_path)]) == 2


def test_ray_backend_missing_is_a_clear_error(runs, tmp_path, capsys, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    _, base, _, _ = runs
    assert main(base + ["--out", str(tmp_path / "r"), "--backend", "ray"]) == 2
    assert "pip install 'simmees[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray cluster in separate processes (``ray start --head --block``, its own temp
    dir, no dashboard, no usage stats, 2 CPUs); yields its address. Teardown ends that process
    group only (``ray stop`` would end every Ray instance of the user on the machine)."""
    pytest.importorskip("ray")
    import os
    import secrets
    import shutil
    import signal
    import subprocess
    import sys
    import tempfile
    import time
    from pathlib import Path

    exe = Path(sys.executable).with_name("ray")
    assert exe.exists(), f"ray CLI missing next to {sys.executable}"
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: unix socket paths <= 107 chars
    # Ray >= 2.61 refuses to start a cluster without an auth token (token mode is its
    # default): the cluster, the probe and this process's driver share one, as a user's would
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=os.pathsep.join(sys.path),
               OMP_NUM_THREADS="1", **auth)
    saved = {k: os.environ.get(k) for k in auth}
    proc = subprocess.Popen(
        [str(exe), "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
         f"--temp-dir={temp}", "--include-dashboard=false", "--disable-usage-stats",
         "--object-store-memory=100000000", "--node-ip-address=127.0.0.1"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 180
        while True:  # up once a driver can connect
            if proc.poll() is not None:
                pytest.fail(f"ray start exited {proc.returncode}: {proc.stdout.read()[-2000:]}")
            probe = subprocess.run(
                [sys.executable, "-c", f"import ray; ray.init(address={address!r}, "
                 "logging_level='ERROR'); print(ray.cluster_resources().get('CPU'))"],
                env=env, capture_output=True, text=True, timeout=120)
            if probe.returncode == 0 and probe.stdout.strip().endswith("2.0"):
                break
            if time.monotonic() > deadline:
                pytest.fail(f"ray cluster not up in 180 s: {probe.stderr[-2000:]}")
            time.sleep(2)
        os.environ.update(auth)  # the in-process driver (simmees generate --backend ray)
        yield address
    finally:
        for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 10)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait)
                break
            except subprocess.TimeoutExpired:
                continue
        shutil.rmtree(temp, ignore_errors=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_ray_backend_equals_local(runs, tmp_path, ray_cluster):
    """``--backend ray --ray-address`` on a cluster started as separate processes writes the
    same scene files, byte for byte in every array, as the local backend."""
    _, base, one, _ = runs
    out = tmp_path / "ray"
    args = ["-q"] + base[:-2] + ["--workers", "2", "--out", str(out), "--backend", "ray",
                                 "--ray-address", ray_cluster]
    assert main(args) == 0
    assert main(["verify", str(out)]) == 0
    assert_same_scenes(one, out)
    for sid in range(SCENES):  # labels byte for byte (assert_same_scenes compares values)
        with h5py.File(one / "scenes" / scene_filename(sid)) as fa, \
                h5py.File(out / "scenes" / scene_filename(sid)) as fb:
            for name, g in fa["end_effectors"].items():
                assert g["label"][()].tobytes() == fb["end_effectors"][name]["label"][()].tobytes()


def test_ray_cluster_refusing_the_token_is_a_clear_error(runs, tmp_path, ray_cluster):
    """A driver without the cluster's token (Ray >= 2.61 clusters require one) gets one line
    naming RAY_AUTH_TOKEN, not Ray's traceback (before: an AuthenticationError traceback)."""
    import os
    import subprocess
    import sys

    if not hasattr(pytest.importorskip("ray").exceptions, "AuthenticationError"):
        pytest.skip("this Ray has no token authentication")
    _, base, _, _ = runs
    env = dict(os.environ, RAY_AUTH_TOKEN="0" * 64)  # not the cluster's
    proc = subprocess.run(
        [sys.executable, "-m", "simmees", "-q"] + base + ["--out", str(tmp_path / "r"),
                                                         "--backend", "ray",
                                                         "--ray-address", ray_cluster],
        env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("simmees generate: error: the Ray cluster at") and \
        "RAY_AUTH_TOKEN" in last
    assert "Traceback" not in proc.stderr
