"""torch Datasets on one generated tiny dataset: samples against the stored scene, frames,
resampling rule, collate, transforms, workers, errors, splits, the docs example."""

import gc
import json
import pickle
import re
import shutil
import subprocess
import sys
from multiprocessing.reduction import ForkingPickler
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from simmees.cli import main
from simmees.datasets import (
    CUP_RADIUS,
    DatasetNotFoundError,
    SimGraspDataset,
    SimMEESDataset,
    SimMEESFrames,
    SimSuctionDataset,
    collate,
    collate_pad,
)
from simmees.datasets.base import ArrayCache
from simmees.datasets.format import read_scene, scene_filename
from simmees.datasets.pointcloud import frame_cloud, pixel_normals, resample_indices
from simmees.datasets.splits import check_splits, make_splits, object_splits
from simmees.datasets.transforms import Compose, Jitter, RandomCrop, RandomSE3Vertical, Subsample

# (the module, not the function: importing it by name first would shadow ``collate``)
collate_module = sys.modules["simmees.datasets.collate"]

DOCS = Path(__file__).resolve().parents[1] / "docs" / "datasets.md"


@pytest.fixture(scope="session")
def root(tiny_dataset):
    return tiny_dataset


def _scene(root, sid):
    return read_scene(root / "scenes" / scene_filename(sid))


def test_no_simulator_import():
    code = ("import sys, simmees.datasets, simmees.datasets.transforms, simmees.datasets.splits,"
            "simmees.datasets.crop, simmees.datasets.dense, simmees.datasets.grasp,"
            "simmees.datasets.suction;"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('pybullet', 'open3d') or "
            "m.startswith('simmees.generation')]; print(bad); assert not bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cup_radius_matches_the_end_effector_models():
    from simmees.assets.end_effectors import builtin_spec

    for name, r in CUP_RADIUS.items():
        assert builtin_spec(name).cup_radius == pytest.approx(r)


def test_grasp_sample_matches_the_scene_file(root):
    ds = SimGraspDataset(root, split="train", end_effector="robotiq_2f140", num_points=500)
    assert len(ds) == 2 * len(ds.scene_ids) and "robotiq_2f140" in repr(ds)
    for i in range(len(ds)):
        s = ds[i]
        m = s["meta"]
        assert m == ds.meta(i) and m["end_effector"] == "robotiq_2f140"
        rec = _scene(root, m["scene_id"])
        f = m["frame_id"]
        T_wc = rec.frames["cam_pose"][f]
        assert s["points"].shape == (500, 3) and s["points"].dtype == np.float32
        assert s["normals"].shape == (500, 3) and s["colors"].shape == (500, 3)
        world = s["points"] @ T_wc[:3, :3].T + T_wc[:3, 3]
        ground = s["point_instance"] == 0
        assert np.abs(world[ground, 2]).max() < 2e-3  # ground points lie on z = 0
        up = s["normals"][ground] @ T_wc[:3, :3].T
        assert np.median(up[:, 2]) > 0.99  # ground normals point up, toward the camera side
        assert (np.einsum("ij,ij->i", s["normals"], s["points"]) < 0).all()
        r, c = s["point_pixel"].T
        assert np.array_equal(s["point_instance"], rec.frames["instance_mask"][f][r, c])
        assert np.allclose(s["points"][:, 2], rec.frames["depth"][f][r, c])
        ee = rec.end_effectors["robotiq_2f140"]
        visible = np.flatnonzero(rec.frames["visible_pixels"][f] > 0) + 1
        rows = np.flatnonzero(np.isin(ee.candidates["instance_ids"], visible))
        assert np.array_equal(s["grasp_candidate_id"], rows)
        expect = np.linalg.inv(T_wc) @ ee.candidates["poses"][rows]
        assert np.allclose(s["grasp_poses"], expect, atol=1e-5)
        assert np.array_equal(s["grasp_success"], ee.label[rows])
        assert np.allclose(s["grasp_widths"], ee.candidates["widths"][rows])
        for stage, v in ee.stages.items():
            assert np.array_equal(s[f"grasp_stage_{stage}"], v[rows])


def test_meta_reads_no_file(root):
    ds = SimGraspDataset(root)
    metas = [ds.meta(i) for i in range(len(ds))]
    assert not ds._files and metas[-1]["index"] == len(ds) - 1
    with pytest.raises(IndexError):
        ds.meta(len(ds))


def test_resampling_rule(root):
    ds = SimGraspDataset(root, num_points=20000, crop=None)  # 160 x 120 = 19200 pixels < 20000
    s = ds[0]
    rec = _scene(root, s["meta"]["scene_id"])
    valid = int((rec.frames["depth"][s["meta"]["frame_id"]] > 0).sum())
    flat = s["point_pixel"][:, 0] * 160 + s["point_pixel"][:, 1]
    assert len(np.unique(flat)) == valid  # every valid pixel once, the rest repeats
    small = SimGraspDataset(root, num_points=300, crop=None)[0]["point_pixel"]
    assert len(np.unique(small[:, 0] * 160 + small[:, 1])) == 300
    idx = resample_indices(5, 12, np.random.default_rng(0))
    assert sorted(set(idx.tolist())) == [0, 1, 2, 3, 4] and len(idx) == 12
    with pytest.raises(ValueError):
        resample_indices(0, 3, np.random.default_rng(0))
    a, b = SimGraspDataset(root, num_points=300), SimGraspDataset(root, num_points=300, seed=1)
    assert np.array_equal(a[1]["points"], SimGraspDataset(root, num_points=300)[1]["points"])
    assert not np.array_equal(a[1]["points"], b[1]["points"])
    first = a[1]["points"]
    a.set_epoch(1)
    assert not np.array_equal(first, a[1]["points"])


def test_suction_and_point_labels(root):
    ds = SimSuctionDataset(root, end_effector="suction_25mm", num_points=2000, point_labels=True)
    for i in range(len(ds)):
        s = ds[i]
        rec = _scene(root, s["meta"]["scene_id"])
        T_wc = rec.frames["cam_pose"][s["meta"]["frame_id"]]
        ee = rec.end_effectors["suction_25mm"]
        rows = s["suction_candidate_id"]
        world = s["suction_points"] @ T_wc[:3, :3].T + T_wc[:3, 3]
        assert np.allclose(world, ee.candidates["points"][rows], atol=1e-5)
        assert np.allclose(s["suction_normals"] @ T_wc[:3, :3].T, ee.candidates["normals"][rows],
                           atol=1e-5)
        good = s["suction_points"][s["suction_success"] == 1]
        d = np.linalg.norm(s["points"][:, None] - good[None], axis=-1) if len(good) else None
        expect = (d.min(axis=1) <= 0.025) if d is not None else np.zeros(2000, bool)
        assert np.array_equal(s["point_label"].astype(bool), expect)
        assert set(s) >= {"suction_stage_approach", "suction_stage_seal", "suction_success"}


def test_all_end_effectors_in_one_sample(root):
    ds = SimMEESDataset(root, end_effector="all", num_points=400)
    s = ds[2]
    assert sorted(s["end_effectors"]) == sorted(
        ["fetch", "robotiq_2f140", "suction_15mm", "suction_25mm"])
    one = SimGraspDataset(root, end_effector="fetch", num_points=400)[2]
    assert np.array_equal(s["points"], one["points"])
    assert np.array_equal(s["end_effectors"]["fetch"]["grasp_poses"], one["grasp_poses"])
    cup = SimSuctionDataset(root, end_effector="suction_15mm", num_points=400)[2]
    assert np.array_equal(s["end_effectors"]["suction_15mm"]["suction_points"],
                          cup["suction_points"])
    assert ds.meta(2)["end_effector"] == "fetch+robotiq_2f140+suction_15mm+suction_25mm"
    b = collate([ds[0], ds[1]])
    assert b["end_effectors"]["fetch"]["grasp_batch"].max() <= 1


def test_frames(root):
    ds = SimMEESFrames(root, split="train")
    s = ds[1]
    rec = _scene(root, s["meta"]["scene_id"])
    f = s["meta"]["frame_id"]
    assert np.array_equal(s["rgb"], rec.frames["rgb"][f]) and s["rgb"].dtype == np.uint8
    assert np.array_equal(s["instance_mask"], rec.frames["instance_mask"][f])
    assert np.array_equal(s["boxes_2d"], rec.frames["boxes_2d"][f])
    assert np.array_equal(s["object_ids"], rec.instances["object_id"])
    assert np.allclose(s["cam_pose"], rec.frames["cam_pose"][f])
    few = SimMEESFrames(root, keys=("rgb", "boxes_2d"))[0]
    assert set(few) == {"rgb", "boxes_2d", "meta"}
    b = collate_pad([ds[0], ds[1]])
    assert b["rgb"].shape == (2, 120, 160, 3) and b["instance_mask"].shape[0] == 2
    assert b["instance_mask"].dtype == torch.int32 and b["instance_mask"].shape == (2, 120, 160)
    k = [len(ds[i]["boxes_2d"]) for i in (0, 1)]
    assert b["objects_mask"].sum() == sum(k) and b["boxes_2d"].shape == (2, max(k), 4)
    with pytest.raises(ValueError, match="valid: rgb"):
        SimMEESFrames(root, keys=("colour",))


def _fake(m, n=5):
    return {"points": np.zeros((n, 3), np.float32),
            "grasp_poses": np.tile(np.eye(4, dtype=np.float32), (m, 1, 1)) * (m + 1),
            "grasp_success": np.arange(m, dtype=np.int8), "K": np.eye(3, dtype=np.float32),
            "meta": {"index": m}}


def test_collate_concat_and_pad():
    batch = [_fake(2), _fake(0), _fake(3)]
    c = collate(batch)
    assert c["grasp_poses"].shape == (5, 4, 4) and c["points"].shape == (3, 5, 3)
    assert c["grasp_batch"].tolist() == [0, 0, 2, 2, 2]
    assert c["grasp_success"].tolist() == [0, 1, 0, 1, 2] and c["K"].shape == (3, 3, 3)
    assert [m["index"] for m in c["meta"]] == [2, 0, 3]
    p = collate_pad(batch)
    assert p["grasp_poses"].shape == (3, 3, 4, 4)
    assert p["grasp_mask"].tolist() == [[True, True, False], [False] * 3, [True] * 3]
    assert torch.equal(p["grasp_poses"][2, :3], c["grasp_poses"][2:])
    ragged = collate([_fake(1, n=4), _fake(1, n=6)])
    assert ragged["points"].shape == (10, 3) and ragged["point_batch"].tolist() == [0] * 4 + [1] * 6
    assert collate_pad([_fake(1, n=4), _fake(1, n=6)])["point_mask"].sum() == 10
    bad = _fake(1)
    bad["K"] = np.eye(4)
    with pytest.raises(ValueError, match="different shapes"):
        collate([_fake(1), bad])


def test_transforms_move_points_and_grasps_together(root):
    plain = SimGraspDataset(root, end_effector="fetch", num_points=800)
    aug = SimGraspDataset(root, end_effector="fetch", num_points=800,
                          transforms=Compose([RandomSE3Vertical(max_translation=0.05)]))
    a, b = plain[3], aug[3]
    T = b["transform"].astype(np.float64)
    assert np.allclose(b["points"], a["points"] @ T[:3, :3].T + T[:3, 3], atol=1e-5)
    assert np.allclose(b["grasp_poses"], T @ a["grasp_poses"], atol=1e-5)
    assert np.allclose(b["normals"], a["normals"] @ T[:3, :3].T, atol=1e-5)
    T_wc = b["cam_pose"].astype(np.float64)
    ground = (b["points"] @ T_wc[:3, :3].T + T_wc[:3, 3])[b["point_instance"] == 0]
    assert np.abs(ground[:, 2]).max() < 3e-3  # rotated about the vertical: still on z = 0
    assert not np.allclose(T, np.eye(4))
    crop = SimGraspDataset(root, end_effector="fetch", num_points=800,
                           transforms=Compose([RandomCrop(0.05), Subsample(128), Jitter()]))
    c = crop[3]
    assert c["points"].shape == (128, 3) and c["point_instance"].shape == (128,)
    centre_ok = np.linalg.norm(c["normals"], axis=1)
    assert np.allclose(centre_ok, 1, atol=1e-4)
    cc = SimGraspDataset(root, end_effector="fetch", num_points=800, transforms=RandomCrop(0.05))[3]
    d = np.linalg.norm(cc["points"][:, None] - cc["points"][None], axis=-1)
    assert d.max() <= 0.1 + 1e-6 and len(cc["points"]) < 800
    assert len(cc["grasp_poses"]) == len(cc["grasp_success"]) == len(cc["grasp_stage_dynamics"])


def _same_sample(a, b):
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same_sample(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return (a.dtype == b.dtype and a.shape == b.shape
                and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    return a == b


def test_scene_array_cache_is_bounded_and_changes_no_value(root):
    uncached = SimMEESDataset(root, num_points=300, point_labels=True, cache_bytes=0)
    cached = SimMEESDataset(root, num_points=300, point_labels=True)
    small = SimMEESDataset(root, num_points=300, point_labels=True, cache_bytes=3000)
    for _ in range(2):  # the second pass is served from the caches
        for i in range(len(cached)):
            ref = uncached[i]
            assert _same_sample(cached[i], ref) and _same_sample(small[i], ref)
            assert small._cache.nbytes <= 3000
    assert len(uncached._cache) == 0 and cached._cache.hits > cached._cache.misses > 0
    # the crop's pixels of each frame are among them (the same for every sample of a frame)
    crop_keys = {(k[0], k[2][1]) for k in cached._cache._arrays
                 if k[1] == "derived" and k[2][0] == "crop pixels"}
    assert crop_keys == set(zip(cached._scene_of.tolist(), cached._frame_of.tolist(),
                                strict=True))
    assert 0 < len(small._cache) < len(cached._cache)
    assert all(not a.flags.writeable for a in cached._cache._arrays.values())
    s = cached[0]  # what a sample holds is its own: writing it changes no later sample
    s["K"][:] = 0
    s["end_effectors"]["fetch"]["grasp_poses"][:] = 0
    assert _same_sample(cached[0], uncached[0])
    frames = SimMEESFrames(root)
    f = frames[0]
    f["visible_pixels"][:] = -1
    f["boxes_2d"][:] = -7
    assert _same_sample(frames[0], SimMEESFrames(root, cache_bytes=0)[0])
    assert len(pickle.loads(pickle.dumps(cached))._cache) == 0  # not shipped to workers
    cached.close()
    assert len(cached._cache) == 0 and cached._cache.nbytes == 0

    loads = []
    lru = ArrayCache(max_bytes=3 * (800 + 128))

    def load(k):
        return lambda: loads.append(k) or np.full(100, k, np.float64)  # 800 bytes each

    for k in (1, 2, 3, 1, 4):  # 4 evicts the least recently used: 2
        assert np.array_equal(lru.get(k, load(k)), np.full(100, k))
    assert loads == [1, 2, 3, 4] and sorted(lru._arrays) == [1, 3, 4]
    assert lru.nbytes == 3 * (800 + 128) and (lru.hits, lru.misses) == (1, 4)
    big = lru.get("big", lambda: np.zeros(1000))  # larger than the budget: served, not kept
    assert len(big) == 1000 and "big" not in lru._arrays and lru.nbytes <= lru.max_bytes


def test_reused_image_buffers_never_reach_a_sample(root):
    ds = SimGraspDataset(root, end_effector="fetch", num_points=500)
    first = ds[0]
    kept = {k: v.copy() for k, v in first.items() if isinstance(v, np.ndarray)}
    for i in range(1, len(ds)):
        ds[i]  # reads other frames into the same buffers
    assert all(np.array_equal(first[k], v, equal_nan=v.dtype.kind == "f")
               for k, v in kept.items())
    assert _same_sample(ds[0], first)


def _reference_normals(depth, K, u, v):
    """The documented normal rule, written out with 2-D indexing (the reader's fast path pads
    the image and gathers flat neighbours; it must give the same bits)."""
    h, w = depth.shape
    z = depth[v, u].astype(np.float32)

    def deriv(du, dv):
        up, vp, um, vm = u + du, v + dv, u - du, v - dv
        zp = depth[np.minimum(vp, h - 1), np.minimum(up, w - 1)]
        zm = depth[np.maximum(vm, 0), np.maximum(um, 0)]
        dp, dm = zp - z, z - zm
        tol = 0.1 * z
        ok_p = (up < w) & (vp < h) & (zp > 0) & (np.abs(dp) <= tol)
        ok_m = (um >= 0) & (vm >= 0) & (zm > 0) & (np.abs(dm) <= tol)
        agree = np.abs(dp - dm) <= 0.5 * np.maximum(np.abs(dp), np.abs(dm)) + 1e-7
        smaller = np.where(np.abs(dp) <= np.abs(dm), dp, dm)
        d = np.where(ok_p, dp, np.where(ok_m, dm, 0.0))
        return np.where(ok_p & ok_m, np.where(agree, 0.5 * (dp + dm), smaller), d)

    a, b = deriv(1, 0), deriv(0, 1)
    fx, fy, cx, cy = (np.float32(x) for x in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    n = np.stack([fx * a, fy * b, -(z + (u.astype(np.float32) - cx) * a
                                    + (v.astype(np.float32) - cy) * b)], axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_cloud_fast_path_gives_the_reference_bits():
    K = np.array([[120.0, 0, 80.5], [0, 118.0, 60.5], [0, 0, 1]])
    for seed in range(6):
        r = np.random.default_rng(seed)
        depth = (1 + 0.02 * np.cumsum(r.standard_normal((120, 160)), axis=1)).astype(np.float32)
        depth[r.random(depth.shape) < 0.15] = 0  # holes
        depth[r.random(depth.shape) < 0.1] *= 1.2  # jumps
        if seed % 2:
            depth[:, :3] = 0  # a border without returns
        inst = r.integers(0, 4, depth.shape).astype(np.uint16)
        rgb = r.integers(0, 256, (*depth.shape, 3), dtype=np.uint8)
        n_valid = int((depth > 0).sum())
        for num in (500, n_valid + 300):  # without and with replacement
            c = frame_cloud(depth, K, inst, num, np.random.default_rng(seed), rgb=rgb)
            pix = np.flatnonzero(depth.ravel() > 0)[
                resample_indices(n_valid, num, np.random.default_rng(seed))]
            v, u = np.divmod(pix, 160)
            assert np.array_equal(c["point_pixel"], np.stack([v, u], 1).astype(np.int32))
            z = depth.ravel()[pix].astype(np.float64)
            pts = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], 1)
            assert np.array_equal(c["points"], pts.astype(np.float32))
            ref = _reference_normals(depth, K, u, v)
            assert np.array_equal(c["normals"].view(np.int32), ref.view(np.int32))
            assert np.array_equal(pixel_normals(depth, K, u, v), c["normals"])
            assert np.array_equal(c["colors"],
                                  rgb.reshape(-1, 3)[pix].astype(np.float32) / np.float32(255))
            assert np.array_equal(c["point_instance"], inst.ravel()[pix].astype(np.int32))


def _tensors(b):
    for v in b.values():
        if isinstance(v, dict):
            yield from _tensors(v)
        elif isinstance(v, torch.Tensor):
            yield v


def _in_one_block(ts):
    """The tensors' memory is one 64-byte-aligned run (views of one batch block)."""
    lo = min(t.data_ptr() for t in ts)
    hi = max(t.data_ptr() + t.nbytes for t in ts)
    return hi - lo <= sum(-(-t.nbytes // 64) * 64 for t in ts)


def _same_tensors(p, s):
    tp, ts = list(_tensors(p)), list(_tensors(s))
    assert list(p) == list(s) and len(tp) == len(ts)
    for a, b in zip(tp, ts, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and a.stride() == b.stride()
        assert torch.equal(a, b) or torch.isclose(a, b, rtol=0, atol=0, equal_nan=True).all()
    return tp, ts


@pytest.mark.parametrize("pooled", [True, False])
def test_worker_collate_puts_a_batch_in_one_shared_block(root, monkeypatch, pooled):
    samples = [SimMEESDataset(root, num_points=200, point_labels=True)[i] for i in range(3)]
    frames = [SimMEESFrames(root)[i] for i in range(2)]
    plain = [fn(b) for fn in (collate, collate_pad) for b in (samples, frames)]
    monkeypatch.setattr(torch.utils.data, "get_worker_info", lambda: object())
    if not pooled:  # torch's shared-memory allocator, where os.memfd_create is missing
        monkeypatch.setattr(collate_module, "_pool", lambda: None)
    shared = [fn(b) for fn in (collate, collate_pad) for b in (samples, frames)]
    for p, s in zip(plain, shared, strict=True):
        tp, ts = _same_tensors(p, s)
        full = [t for t in ts if t.numel()]
        assert not any(t.is_shared() for t in tp)
        if not pooled:
            assert len({t.untyped_storage().data_ptr() for t in full}) == 1
            assert all(t.is_shared() for t in full) and type(s) is dict
            continue
        assert _in_one_block(full)
        # one memfd block: pickled for the main process as its descriptor plus the layout
        assert isinstance(s, collate_module._PooledBatch)
        data = ForkingPickler.dumps(s)
        assert len(data) < 20_000 < sum(t.nbytes for t in full)
        got = pickle.loads(data)
        assert type(got) is dict
        _, tg = _same_tensors(p, got)
        assert _in_one_block([t for t in tg if t.numel()])
    # a view a user's collate_fn makes of a batch tensor crosses as a view too
    s = shared[0]
    s["points_t"] = s["points"].transpose(1, 2)
    s["points_2"] = s["points"][:, ::2]
    got = pickle.loads(ForkingPickler.dumps(s))
    for key in ("points_t", "points_2"):
        assert torch.equal(got[key], s[key]) and got[key].stride() == s[key].stride()


def test_pooled_blocks_are_reused_only_once_both_sides_are_done(root, monkeypatch):
    samples = [SimGraspDataset(root, num_points=300)[i] for i in range(2)]
    monkeypatch.setattr(torch.utils.data, "get_worker_info", lambda: object())
    monkeypatch.setattr(collate_module, "_POOL", None)
    gc.disable()  # references alone must free a block (a cycle kept it until a collection)
    try:
        first = collate(samples)
        block = first._block
        got = pickle.loads(ForkingPickler.dumps(first))  # the main process's copy
        del first
        second = collate(samples)  # the main process still holds the first batch: a new block
        assert second._block is not block
        before = got["points"].clone()
        second["points"].fill_(7.0)
        assert torch.equal(got["points"], before)
        keep = got["point_instance"]  # one tensor keeps the whole batch
        del got, second
        assert collate(samples)._block is not block
        del keep
        third = collate(samples)
        assert third._block is block and len(collate_module._POOL.blocks) <= 2
    finally:
        gc.enable()


def test_a_large_batch_does_not_keep_its_block(root, monkeypatch):
    samples = [SimGraspDataset(root, num_points=300)[i] for i in range(2)]
    monkeypatch.setattr(torch.utils.data, "get_worker_info", lambda: object())
    monkeypatch.setattr(collate_module, "_POOL", None)
    big = collate(samples * 100)  # a much larger batch than the others: a block of its own
    assert max(b.nbytes for b in collate_module._POOL.blocks) > 2 ** 21
    del big
    collate(samples)  # closed once free, when a far smaller batch comes
    assert max(b.nbytes for b in collate_module._POOL.blocks) < 2 ** 20


def test_workers_give_identical_batches(root):
    ds = SimMEESDataset(root, num_points=256, point_labels=True,
                        transforms=Compose([RandomSE3Vertical(), Jitter()]))
    out = []
    for workers in (2, 0):
        g = torch.Generator().manual_seed(7)
        out.append(list(DataLoader(ds, batch_size=2, shuffle=True, generator=g,
                                   collate_fn=collate, num_workers=workers)))
        if workers:
            assert not ds._files  # the workers opened their own handles, the parent none
            assert len(ds._cache) == 0
            # every tensor of a batch a view of one block from the worker (one mapping)
            assert _in_one_block([t for t in _tensors(out[0][0]) if t.numel()])
    assert len(out[0]) == len(out[1]) == (len(ds) + 1) // 2 > 0

    def same(x, y):
        if isinstance(x, dict):
            return x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)
        if isinstance(x, list):
            return x == y
        return x.dtype == y.dtype and x.shape == y.shape and bool(
            torch.equal(x, y) or (x.is_floating_point() and torch.isclose(
                x, y, rtol=0, atol=0, equal_nan=True).all()))

    for b0, b2 in zip(*out, strict=True):
        assert same(b0, b2)


def test_errors_name_what_is_missing(root, tmp_path):
    with pytest.raises(DatasetNotFoundError, match="simmees generate"):
        SimGraspDataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetNotFoundError, match="no manifest.json.*simmees generate"):
        SimGraspDataset(tmp_path / "empty")
    with pytest.raises(ValueError, match="valid splits: test, train, val"):
        SimGraspDataset(root, split="training")
    with pytest.raises(ValueError, match="simmees splits"):
        SimGraspDataset(root, split="test_novel")
    with pytest.raises(ValueError, match="valid: fetch, robotiq_2f140"):
        SimGraspDataset(root, end_effector="suction_15mm")
    with pytest.raises(ValueError, match="valid: suction_15mm, suction_25mm"):
        SimSuctionDataset(root, end_effector="suction_20mm")
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    man = json.loads((copy / "manifest.json").read_text())
    man["scenes"]["0"]["status"] = "pending"
    (copy / "manifest.json").write_text(json.dumps(man))
    (copy / "scenes" / scene_filename(1)).unlink()
    with pytest.raises(DatasetNotFoundError, match=r"0 \(pending\).*1 \(file .* missing\)"):
        SimGraspDataset(copy, split="train")
    ds = SimGraspDataset(copy, split="train", skip_incomplete=True)
    assert 0 not in ds.scene_ids and 1 not in ds.scene_ids


def test_object_splits_rule_on_many_scenes():
    rng = np.random.default_rng(3)
    cats = [f"c{i}" for i in range(40)]
    contents = {}
    for sid in range(300):
        objs = rng.integers(0, 400, size=rng.integers(1, 4))
        contents[sid] = (frozenset(int(o) for o in objs),
                         frozenset(cats[int(o) % 40] for o in objs))
    sp = object_splits(contents, seed=0)
    assert check_splits(contents, sp) == []
    assert sorted(s for v in sp.values() for s in v) == list(range(300))
    for name in ("train", "val", "test_seen", "test_similar", "test_novel"):
        assert sp[name], name
    assert sp == object_splits(contents, seed=0) and sp != object_splits(contents, seed=1)
    broken = dict(sp, train=sp["train"] + sp["test_novel"][:1])
    assert check_splits(contents, broken)


def test_splits_cli_and_old_files(root, tmp_path, capsys):
    copy = tmp_path / "old"
    shutil.copytree(root, copy)
    old = [int(x) for x in (copy / "splits" / "test.txt").read_text().split()]
    assert SimGraspDataset(copy, split="test").scene_ids == old  # as generated: still read
    assert main(["splits", str(copy), "--seed", "3"]) == 0
    assert "train" in capsys.readouterr().out
    names = sorted(p.stem for p in (copy / "splits").glob("*.txt"))
    assert names == ["test_novel", "test_seen", "test_similar", "train", "unused", "val"]
    assert json.loads((copy / "splits" / "scheme.json").read_text())["seed"] == 3
    ids = [int(x) for p in (copy / "splits").glob("*.txt") for x in p.read_text().split()]
    assert sorted(ids) == [0, 1, 2]
    assert len(SimGraspDataset(copy, split="train")) > 0
    make_splits(copy, scheme="range")
    assert sorted(p.stem for p in (copy / "splits").glob("*.txt")) == ["test", "train", "val"]
    assert main(["splits", str(tmp_path)]) == 2


def test_docs_training_loop_runs(root):
    text = DOCS.read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert "num_workers=2" in code and "collate_fn=" in code
    code = code.replace('"data/demo"', repr(str(root)))
    namespace: dict = {}
    exec(compile(code, str(DOCS), "exec"), namespace)
    assert namespace["steps"] > 0 and np.isfinite(namespace["last_loss"])


def test_verify_accepts_regenerated_splits_and_catches_broken_ones(root, tmp_path):
    """`simmees verify` used to flag every dataset re-split by `simmees splits`."""
    from simmees.datasets.verify import verify_dataset

    copy = tmp_path / "resplit"
    shutil.copytree(root, copy)
    make_splits(copy, scheme="objects", seed=0)
    assert not [p for p in verify_dataset(copy).problems if p.startswith("splits")]
    train = (copy / "splits" / "train.txt").read_text()
    (copy / "splits" / "val.txt").write_text(train)  # the same scenes in two splits
    assert any("more than one split" in p for p in verify_dataset(copy).problems)


def test_read_frame_matches_h5py_for_every_layout(root):
    from simmees.datasets.base import CachedFile

    f = CachedFile(root / "scenes" / scene_filename(0))
    try:
        for key in ("depth", "instance_mask", "rgb"):
            path = f"frames/{key}"
            ref = f.file[path]
            n, shape = ref.shape[0], ref.shape[1:]
            padded = np.full((shape[0] + 2, shape[1] + 1, *shape[2:]), 9, ref.dtype)
            plain = np.empty(shape, ref.dtype)
            for frame in [*range(n), *reversed(range(n))]:  # the spaces are reused
                assert np.array_equal(f.read_frame(path, frame), ref[frame])
                assert np.array_equal(f.read_frame(path, frame, plain), ref[frame])
                f.read_frame(path, frame, padded, (1, 0) + (0,) * (len(shape) - 2))
                assert np.array_equal(padded[1:-1, :-1], ref[frame])
                assert (padded[0] == 9).all() and (padded[:, -1] == 9).all()
            with pytest.raises(IndexError):
                f.read_frame(path, n)
    finally:
        f.close()
