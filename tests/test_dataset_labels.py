"""Learning-ready samples (issue 14): the workspace crop, dense labels for every end effector,
the dynamics outcome, one ``end_effector=`` keyword, torch Dataset behaviour, transforms."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from simmees.datasets import SimGraspDataset, SimMEESDataset, SimSuctionDataset, collate
from simmees.datasets.crop import WorkspaceCrop
from simmees.datasets.dense import (
    FINGER_DEPTH,
    MAX_WIDTH,
    DenseLabels,
    jaw_tables,
    suction_tables,
    view_directions,
)
from simmees.datasets.format import read_scene, scene_filename
from simmees.datasets.grasp import REASONS
from simmees.datasets.transforms import Compose, RandomSE3Vertical


@pytest.fixture(scope="module")
def root(tiny_dataset):
    return tiny_dataset


@pytest.fixture(scope="module")
def labelled_root(tmp_path_factory):
    """The tiny dataset drawn with seed 4: its robotiq positives are seen by the frames (298
    labelled points; the shared seed-0 one has none in view since the collision shapes changed,
    nor has seed 3 since they were merged — a different seed changes nothing else here)."""
    from tiny_config import tiny_toml

    from simmees.cli import main

    base = tmp_path_factory.mktemp("labelled")
    cfg = base / "tiny.toml"
    cfg.write_text(tiny_toml().replace('preset = "demo"', 'preset = "demo"\nseed = 4'))
    assert main(["-q", "generate", "--config", str(cfg), "--out", str(base / "data"),
                 "--scenes", "3", "--workers", "1"]) == 0
    return base / "data"


def _rec(root, meta):
    return read_scene(root / "scenes" / scene_filename(meta["scene_id"]))


def _world(sample):
    T = sample["cam_pose"].astype(np.float64)
    return sample["points"] @ T[:3, :3].T + T[:3, 3]


# ----------------------------------------------------------------------------- crop
def test_crop_keeps_objects_and_the_ground_near_them(root):
    crop = WorkspaceCrop(margin=0.05, height=0.1, ground_radius=0.02)
    ds = SimGraspDataset(root, num_points=25000, crop=crop, dense_labels=None)  # > 160 x 120
    plain = SimGraspDataset(root, num_points=25000, crop=None, dense_labels=None)
    tol = crop.cell * np.sqrt(2)
    for i in range(len(ds)):
        s, p = ds[i], plain[i]
        rec = _rec(root, s["meta"])
        cloud = rec.cloud["points"].astype(np.float64)
        tree = cKDTree(cloud[:, :2])
        kept = {tuple(x) for x in s["point_pixel"]}  # more points than pixels: each kept once
        w = _world(p)  # every return of the frame
        dist, _ = tree.query(w[:, :2])
        ground = p["point_instance"] == 0
        top = cloud[:, 2].max()
        for j, px in enumerate(map(tuple, p["point_pixel"])):
            if ground[j] and dist[j] > crop.ground_radius + tol:
                assert px not in kept  # far ground (the 20 m floor) is dropped
            elif ground[j] and dist[j] < crop.ground_radius - tol:
                assert px in kept  # the ground around the pile is kept
            elif not ground[j]:
                assert (px in kept) == bool(w[j, 2] <= top + crop.height)
        assert (s["point_instance"] > 0).mean() > (p["point_instance"] > 0).mean()


def test_crop_none_and_no_ground(root):
    s = SimGraspDataset(root, num_points=25000, crop=WorkspaceCrop(ground_radius=0.0),
                        dense_labels=None)[1]
    w = _world(s)
    ground = s["point_instance"] == 0
    rec = _rec(root, s["meta"])
    d, _ = cKDTree(rec.cloud["points"][:, :2]).query(w[ground, :2])
    assert (len(d) == 0 or d.max() <= 0.005 * 1.5) and (~ground).sum() > 0
    everything = SimGraspDataset(root, num_points=25000, crop=WorkspaceCrop(ground_radius=None),
                                 dense_labels=None)[1]
    assert ground.sum() < (everything["point_instance"] == 0).sum()
    assert np.abs(_world(everything)[:, :2]).max() <= 0.4 + 0.05 + 1e-4  # the workspace box
    with pytest.raises(TypeError, match="WorkspaceCrop"):
        SimGraspDataset(root, crop=0.3)


def test_min_object_points_leaves_small_frames_out(root):
    full = SimGraspDataset(root, dense_labels=None, num_points=100)
    counts = []
    for i in range(len(full)):
        m = full.meta(i)
        counts.append(int(_rec(root, m).frames["visible_pixels"][m["frame_id"]].sum()))
    cut = int(np.median(counts))
    ds = SimGraspDataset(root, dense_labels=None, num_points=100, min_object_points=cut)
    assert len(ds) == sum(c >= cut for c in counts) < len(full)
    assert not ds._files  # opened and closed in __init__, no handle kept
    for i in range(len(ds)):
        m = ds.meta(i)
        assert _rec(root, m).frames["visible_pixels"][m["frame_id"]].sum() >= cut


# ----------------------------------------------------------------------------- dense labels
class _FakeScene:
    """The part of SceneArrays the dense tables read, from a dict."""

    def __init__(self, arrays):
        self.arrays = arrays
        self.cache = {}

    def array(self, path):
        return self.arrays[path]

    def keys(self, path):
        return sorted({k[len(path) + 1:].split("/")[0] for k in self.arrays
                       if k.startswith(path + "/")})

    def derived(self, name, compute):
        if name not in self.cache:
            self.cache[name] = compute()
        return self.cache[name]


def _fake_jaw():
    b = "end_effectors/fetch"
    # grasp point A (4 candidates): success (lift 0.1), collision failure, unknown (dynamics not
    # run), success (lift 0.2); grasp point B (2 candidates): both unknown
    pts = np.array([[0, 0, 0.02]] * 4 + [[0.05, 0, 0.02]] * 2, float)
    return _FakeScene({
        f"{b}/candidates/points": pts,
        f"{b}/candidates/instance_ids": np.array([1, 1, 1, 1, 2, 2]),
        f"{b}/label": np.array([1, 0, 0, 1, 0, 0], np.int8),
        f"{b}/stages/collision": np.array([1, 0, 1, 1, 1, 1], np.int8),
        f"{b}/stages/closing_region": np.array([1, -1, 1, 1, 1, 1], np.int8),
        f"{b}/stages/dynamics": np.array([1, -1, -1, 1, -1, -1], np.int8),
        f"{b}/dynamics/lift": np.array([0.1, np.nan, np.nan, 0.2, np.nan, np.nan]),
    })


def test_jaw_tables_treat_unknown_as_ignore():
    tab = jaw_tables(_fake_jaw(), "fetch", DenseLabels())
    assert np.allclose(tab["points"], [[0, 0, 0.02], [0.05, 0, 0.02]])
    assert tab["graspness"][0] == pytest.approx(2 / 3)  # the unknown candidate is not a failure
    assert np.isnan(tab["graspness"][1])  # nothing known: ignore, not 0
    assert tab["best"].tolist() == [3, -1]  # the success that lifted most


def test_suction_tables_treat_unknown_as_ignore():
    b = "end_effectors/suction_15mm"
    src = _FakeScene({
        f"{b}/candidates/points": np.zeros((3, 3)),
        f"{b}/candidates/instance_ids": np.array([1, 1, 1]),
        f"{b}/label": np.array([1, 0, 0], np.int8),
        f"{b}/stages/approach": np.array([1, 0, 1], np.int8),
        f"{b}/stages/seal": np.array([1, -1, -1], np.int8),
        f"{b}/stages/dynamics": np.array([1, -1, -1], np.int8),
    })
    s = suction_tables(src, "suction_15mm", DenseLabels())["suctionness"]
    assert s[0] == 1 and s[1] == 0 and np.isnan(s[2])


def _reference_nearest(world, inst, gpts, ginst, radius):
    """Brute force: the same-instance candidate point nearest to each query within radius."""
    out = np.full(len(world), -1)
    dmin = np.full(len(world), np.inf)
    for g in range(len(gpts)):
        d = np.linalg.norm(world - gpts[g], axis=1)
        ok = (inst == ginst[g]) & (d <= radius) & (d < dmin)
        out[ok], dmin[ok] = g, d[ok]
    return out, dmin


@pytest.mark.parametrize("name", ["fetch", "suction_25mm"])
def test_dense_labels_follow_the_nearest_candidate(root, name):
    cfg = DenseLabels(radius=0.02)
    cls = SimGraspDataset if name == "fetch" else SimSuctionDataset
    ds = cls(root, end_effector=name, num_points=3000, dense_labels=cfg)
    key = "point_graspness" if name == "fetch" else "point_suctionness"
    labelled = reference = 0
    for i in range(len(ds)):
        s = ds[i]
        src = ds._scene(s["meta"]["scene_id"])
        tab = (jaw_tables if name == "fetch" else suction_tables)(src, name, cfg)
        score = tab["graspness" if name == "fetch" else "suctionness"]
        w = _world(s)
        inst = s["point_instance"]
        ref, dref = _reference_nearest(w, inst, tab["points"], tab["instance"], cfg.radius)
        row = s["point_grasp_candidate" if name == "fetch" else "point_suction_candidate"]
        assert s[key].dtype == np.float32 and s[key].shape == (3000,)
        assert np.isnan(s[key][inst == 0]).all() and (row[inst == 0] == -1).all()
        # a labelled point has a same-instance candidate point within the radius, and the one
        # it took is the nearest to within a voxel diagonal
        gpts, ginst = tab["points"], tab["instance"]
        tree = cKDTree(gpts)
        for j in np.flatnonzero(np.isfinite(s[key]) | (row >= 0)):
            assert ref[j] >= 0
            near = tree.query_ball_point(w[j], dref[j] + cfg.voxel * np.sqrt(3) + 1e-9)
            near = [g for g in near if ginst[g] == inst[j]]
            vals = score[near]
            assert np.any((vals == s[key][j]) | (np.isnan(vals) & np.isnan(s[key][j])))
        labelled += int((row >= 0).sum() if name != "fetch" else np.isfinite(s[key]).sum())
        reference += int((ref >= 0).sum() if name != "fetch"
                         else np.isfinite(score[ref[ref >= 0]]).sum())
    assert reference > 0 and labelled >= 0.9 * reference


def test_jaw_classes_decode_to_the_best_grasp_in_the_camera_frame(labelled_root):
    root = labelled_root
    cfg = DenseLabels(radius=0.02)
    for transforms in (None, RandomSE3Vertical()):
        ds = SimGraspDataset(root, end_effector="robotiq_2f140", num_points=2000,
                             dense_labels=cfg, transforms=transforms)
        views = view_directions(cfg.views)
        checked = 0
        for i in range(len(ds)):
            s = ds[i]
            rows = s["point_grasp_candidate"]
            has = rows >= 0
            for key in ("point_grasp_view", "point_grasp_rotation", "point_grasp_depth",
                        "point_grasp_width"):
                dtype = np.int16 if key == "point_grasp_view" else np.int8
                assert s[key].dtype == dtype and ((s[key] >= 0) == has).all()
            if not has.any():
                continue
            rec = _rec(root, s["meta"])
            ee = rec.end_effectors["robotiq_2f140"]
            T = np.linalg.inv(s["cam_pose"].astype(np.float64))
            if "transform" in s:
                T = s["transform"].astype(np.float64) @ T
            R = T[:3, :3] @ ee.candidates["poses"][rows[has]][:, :3, :3]
            x, y = R[:, :, 0], R[:, :, 1]
            cos = np.einsum("ij,ij->i", views[s["point_grasp_view"][has]], x)
            assert cos.min() > np.cos(np.radians(10))  # nearest of 300 views: < 10 degrees
            # rotation class: the closing axis angle from y0 = (-x_y, x_x, 0), modulo pi
            y0 = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], 1)
            y0 /= np.linalg.norm(y0, axis=1, keepdims=True)
            ang = np.mod(np.arctan2(np.einsum("ij,ij->i", y, np.cross(x, y0)),
                                    np.einsum("ij,ij->i", y, y0)), np.pi)
            centre = (s["point_grasp_rotation"][has] + 0.5) * np.pi / cfg.rotations
            diff = np.abs(np.mod(ang - centre + np.pi / 2, np.pi) - np.pi / 2)
            assert diff.max() <= np.pi / cfg.rotations / 2 + 1e-6
            depth = ee.candidates["depths"][rows[has]]
            step = FINGER_DEPTH["robotiq_2f140"] / cfg.depths
            assert np.array_equal(s["point_grasp_depth"][has],
                                  np.clip(depth // step, 0, cfg.depths - 1))
            checked += int(has.sum())
        assert checked > 0


def test_finger_constants_match_the_end_effector_models():
    from simmees.assets.end_effectors import builtin_spec

    for name in FINGER_DEPTH:
        assert builtin_spec(name).finger_depth == pytest.approx(FINGER_DEPTH[name])
        assert builtin_spec(name).max_width == pytest.approx(MAX_WIDTH[name])


def test_dynamics_reason_and_lift_are_served(root):
    from simmees.generation.dynamics.trials import REASONS as GEN_REASONS

    assert REASONS == tuple(GEN_REASONS)
    s = SimMEESDataset(root, num_points=200)[2]
    rec = _rec(root, s["meta"])
    for name, lab in s["end_effectors"].items():
        pre = "suction" if name.startswith("suction") else "grasp"
        rows = lab[f"{pre}_candidate_id"]
        dyn = rec.end_effectors[name].dynamics
        expect = np.array([REASONS.index(r) if r else -1 for r in dyn["reason"][rows]])
        assert np.array_equal(lab[f"{pre}_reason"], expect)
        assert lab[f"{pre}_reason"].dtype == np.int8
        assert np.array_equal(np.isnan(lab[f"{pre}_lift"]), np.isnan(dyn["lift"][rows]))
        assert np.allclose(lab[f"{pre}_lift"], dyn["lift"][rows], equal_nan=True)
        assert (lab[f"{pre}_reason"] == -1).sum() == np.isnan(lab[f"{pre}_lift"]).sum()
    b = collate([s, s])
    assert b["end_effectors"]["fetch"]["point_graspness"].shape == (2, 200)
    assert b["end_effectors"]["suction_15mm"]["point_suctionness"].shape == (2, 200)


# ----------------------------------------------------------------------------- API
def test_one_end_effector_keyword_and_deprecated_aliases(root):
    new = SimGraspDataset(root, end_effector="robotiq_2f140", num_points=100)
    with pytest.warns(FutureWarning, match="gripper"):
        old = SimGraspDataset(root, gripper="robotiq_2f140", num_points=100)
    assert old.end_effector == old.gripper == "robotiq_2f140"
    assert np.array_equal(old[0]["grasp_poses"], new[0]["grasp_poses"])
    with pytest.warns(FutureWarning, match="cup"):
        cup = SimSuctionDataset(root, cup="suction_25mm", num_points=100)
    assert cup.end_effector == "suction_25mm"
    with pytest.warns(FutureWarning, match="end_effectors"):
        two = SimMEESDataset(root, end_effectors=["fetch", "suction_15mm"], num_points=100)
    assert two.end_effectors == ["fetch", "suction_15mm"]
    assert SimMEESDataset(root, end_effector="suction_15mm").end_effectors == ["suction_15mm"]
    with pytest.raises(ValueError, match="disagree"), pytest.warns(FutureWarning):
        SimGraspDataset(root, end_effector="fetch", gripper="robotiq_2f140")


def test_datasets_are_torch_datasets_and_expand_the_home(root, tmp_path, monkeypatch):
    ds = SimGraspDataset(root, num_points=100)
    assert isinstance(ds, torch.utils.data.Dataset)
    both = ds + SimSuctionDataset(root, num_points=100)
    assert isinstance(both, torch.utils.data.ConcatDataset) and len(both) == 2 * len(ds)
    assert "suction_points" in both[len(ds)]
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "data").symlink_to(root)
    assert len(SimGraspDataset("~/data", num_points=100)) == len(ds)


def test_transforms_with_and_without_rng(root):
    calls = []

    def one(sample):
        calls.append("one")
        sample["tag"] = np.ones(1)
        return sample

    class Two:
        def __call__(self, sample, rng):
            calls.append(type(rng).__name__)
            return sample

    s = SimGraspDataset(root, num_points=100, transforms=one)[0]
    assert calls == ["one"] and "tag" in s
    calls.clear()
    SimGraspDataset(root, num_points=100, transforms=Compose([one, Two()]))[0]
    assert calls == ["one", "Generator"]
    calls.clear()
    SimGraspDataset(root, num_points=100, transforms=lambda x: one(x))[0]
    assert calls == ["one"]


def test_pixel_list_path_gives_the_same_cloud_and_labels(root):
    from simmees.datasets.dense import jaw_point_labels
    from simmees.datasets.pointcloud import UNIQUE, pad_depth, padded_cloud

    r = np.random.default_rng(0)
    depth = (1 + 0.01 * r.random((40, 50))).astype(np.float32)
    depth[r.random(depth.shape) < 0.2] = 0
    K = np.array([[60.0, 0, 25], [0, 60, 20], [0, 0, 1]])
    inst = r.integers(0, 3, depth.shape).astype(np.uint16)
    rgb = r.integers(0, 255, (40, 50, 3), dtype=np.uint8)
    padded = pad_depth(depth)
    pixels = np.flatnonzero(padded.ravel() > 0)
    for n in (300, 5000):  # fewer and more points than pixels
        a = padded_cloud(padded, K, inst, n, np.random.default_rng(1), rgb=rgb)
        b = padded_cloud(padded, K, inst, n, np.random.default_rng(1), rgb=rgb, pixels=pixels)
        assert (UNIQUE in b) == (n > len(pixels))
        b.pop(UNIQUE, None)
        assert list(a) == list(b) and all(np.array_equal(a[k], b[k]) for k in a)
    ds = SimGraspDataset(root, num_points=25000)  # more points than the crop keeps
    s = ds[1]
    src = ds._scene(s["meta"]["scene_id"])
    direct = jaw_point_labels(src, "fetch", ds.dense_labels, s["points"], s["point_instance"],
                              s["cam_pose"])
    for k, v in direct.items():
        assert np.array_equal(s[k], v, equal_nan=True)
    assert UNIQUE not in s
