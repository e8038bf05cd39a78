"""The learned baselines (simmees.learning): training smoke runs, checkpoints, decoding, the
submission and the learned end-effector choice, the CLI verbs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from simmees.cli import main
from simmees.datasets.dense import view_directions
from simmees.eval.submission import check_submission, list_submission
from simmees.learning.features import (
    D_LOCAL,
    PCA_NORMAL_COLUMNS,
    RADII,
    LocalShape,
    local_shape_features,
    pca_normals,
)
from simmees.learning.models import D_IN, PointHeads, point_features
from simmees.learning.predict import decode_grasps, nms_order, predict
from simmees.learning.train import TrainConfig, load_checkpoint, lr_at, train


def test_features_and_heads_shapes():
    pts = torch.rand(2, 50, 3)
    cam = torch.eye(4).expand(2, 4, 4).clone()
    x = point_features(pts, torch.rand(2, 50, 3), torch.rand(2, 50, 3), cam)
    assert x.shape == (2, 50, D_IN)
    assert torch.allclose(x[..., 9], 5 * pts[..., 2])  # height = world z (identity pose)
    net = PointHeads({"view": 300, "rotation": 12}, width=16)
    logits, f = net(x)
    assert logits.shape == (2, 50) and f.shape == (2, 50, 16)
    cls = net.classify(f[0, :7])
    assert cls["view"].shape == (7, 300) and cls["rotation"].shape == (7, 12)


def _plane_and_ball(rng):
    """A tilted plane 0.6 m in front of the camera (z forward) and a 2 cm ball on it."""
    u = rng.uniform(-0.1, 0.1, (3000, 2))
    tilt = np.deg2rad(30)
    n_true = np.array([0.0, -np.sin(tilt), -np.cos(tilt)])  # faces the camera (n · p < 0)
    a = np.array([1.0, 0.0, 0.0])
    b = np.cross(n_true, a)
    plane = np.array([0, 0, 0.6]) + u[:, :1] * a + u[:, 1:] * b
    d = rng.normal(size=(800, 3))
    ball = np.array([0.0, 0, 0.6]) + 0.02 * n_true + 0.02 * d / np.linalg.norm(d, axis=1)[:, None]
    ball = ball[np.einsum("ij,j->i", ball - ball.mean(0), n_true) > -0.005]  # the seen cap
    return plane, ball, n_true


def test_local_shape_sees_a_flat_patch_and_a_bump():
    rng = np.random.default_rng(0)
    plane, ball, n_true = _plane_and_ball(rng)
    p = np.concatenate([plane, ball])
    cam = np.eye(4)
    cam[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # a proper rotation (the camera's pose)
    f = local_shape_features(p, np.tile(-n_true, (len(p), 1)), np.zeros_like(p), cam)
    assert f.shape == (len(p), D_LOCAL) and f.dtype == np.float32 and np.isfinite(f).all()
    r_c = np.linalg.norm(plane - [0, 0, 0.6], axis=1)
    far = (r_c > 0.05) & (r_c < 0.08)  # off the ball's neighbourhoods, inside the plane's edge
    for j in range(len(RADII)):
        npca = f[: len(plane), PCA_NORMAL_COLUMNS[j]]
        # on the plane away from the ball: the PCA normal is the plane's, facing the camera
        assert np.allclose(npca[far], n_true, atol=1e-3)
        curv = f[:, 14 + 11 * j] / 10
        assert curv[: len(plane)][far].max() < 1e-3
        top = len(plane) + np.argmax(ball @ n_true)  # the cap's apex: curved, a bump
        assert curv[top] > 5 * max(curv[: len(plane)][far].max(), 1e-4)
    assert np.allclose(pca_normals(plane, 0.015)[far], n_true, atol=1e-3)
    # the cloud normal handed in is the wrong way round: |n · n_pca| ≈ 1 anyway
    assert np.allclose(f[: len(plane)][far, 17], 1, atol=1e-3)
    sample = {"points": p.astype(np.float32), "normals": np.tile(n_true, (len(p), 1)),
              "colors": np.zeros_like(p), "cam_pose": cam}
    assert LocalShape()(sample, np.random.default_rng(1))["point_features"].shape == f.shape


def test_learning_rate_decays_by_the_factor():
    assert lr_at(2e-3, 10, 0) == pytest.approx(2e-3)
    assert lr_at(2e-3, 10, 1) == pytest.approx(2e-4)
    assert lr_at(2e-3, 10, 0.5) == pytest.approx(1.1e-3)
    assert lr_at(2e-3, 1, 0.7) == pytest.approx(2e-3)


def test_decoding_with_an_approach_uses_it():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(10, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    poses, _ = decode_grasps(np.zeros((10, 3)), np.zeros(10, int), np.arange(10) % 12,
                             np.zeros(10, int), 300, 12, 4, 0.06, approach=x)
    assert np.allclose(poses[:, :3, 0], x)
    assert np.allclose(np.linalg.det(poses[:, :3, :3]), 1)


def test_decoding_inverts_the_dense_label_convention():
    rng = np.random.default_rng(0)
    view = rng.integers(0, 300, 20)
    rot = rng.integers(0, 12, 20)
    poses, depth = decode_grasps(rng.normal(size=(20, 3)), view, rot, np.full(20, 1), 300, 12,
                                 4, 0.06)
    R = poses[:, :3, :3]
    assert np.allclose(np.einsum("nij,nik->njk", R, R), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1)
    assert np.allclose(R[:, :, 0], view_directions(300)[view], atol=1e-6)
    assert np.allclose(depth, 1.5 * 0.06 / 4)
    x, y = R[:, :, 0], R[:, :, 1]
    y0 = np.stack([-x[:, 1], x[:, 0], np.zeros(20)], 1)
    y0 /= np.linalg.norm(y0, axis=1, keepdims=True)
    ang = np.mod(np.arctan2(np.einsum("ij,ij->i", y, np.cross(x, y0)),
                            np.einsum("ij,ij->i", y, y0)), np.pi)
    assert np.array_equal(np.floor(ang / (np.pi / 12)).astype(int), rot)  # the same class
    pts = np.array([[0, 0, 0], [0.01, 0, 0], [0.05, 0, 0]], float)
    assert nms_order(pts, np.array([0.5, 0.9, 0.1]), 0.02, 10).tolist() == [1, 2]


@pytest.mark.parametrize("name", ["fetch", "suction_15mm"])
def test_train_checkpoint_and_predict_a_valid_submission(tiny_dataset, tmp_path, name):
    cfg = TrainConfig(end_effector=name, points=256, batch=2, epochs=2, minutes=2, width=16,
                      workers=0, device="cpu")
    path = train(tiny_dataset, tmp_path / name, cfg)
    model, ckpt = load_checkpoint(path, "cpu")
    assert ckpt["config"]["end_effector"] == name and len(ckpt["history"]) == 2
    assert 1.0 <= ckpt["pos_weight"] <= 20.0  # predict's calibration shift is log of it
    assert json.loads((tmp_path / name / "config.json").read_text())["points"] == 256
    assert bool(model.classes) == (name == "fetch")
    assert ckpt["features"] == 2 and ckpt["format"] == 2
    assert model.local[0].in_features == D_LOCAL
    res = predict([path], tiny_dataset, tmp_path / "sub", split="train", device="cpu",
                  per_frame=10)
    assert res["frames"][name] > 0
    if name == "suction_15mm":  # direction = the PCA normal at the cup's radius (1.5 cm)
        from simmees.learning.train import make_dataset

        s = make_dataset(tiny_dataset, name, "train", 256, seed=0)[0]
        sub = list_submission(tmp_path / "sub")[name]
        rows = np.load(sub[min(sub)])
        n = pca_normals(s["points"], RADII[0])
        i = np.argmin(np.linalg.norm(s["points"][None] - rows[:, None, 4:7], axis=2), axis=1)
        assert np.allclose(rows[:, 4:7], s["points"][i], atol=1e-6)
        assert np.allclose(rows[:, 1:4], n[i], atol=1e-4)
    rep = check_submission(tmp_path / "sub", tiny_dataset)
    assert rep.ok, rep.problems
    files = list_submission(tmp_path / "sub")[name]
    assert len(files) == res["frames"][name]
    assert set(res["selection"].values()) == {name}


def test_a_version_1_checkpoint_still_predicts(tiny_dataset, tmp_path):
    cfg = TrainConfig(end_effector="suction_25mm", points=256, batch=2, epochs=1, width=8,
                      workers=0, device="cpu", features=1)
    path = train(tiny_dataset, tmp_path / "v1", cfg)
    ck = torch.load(path, weights_only=False)
    for k in ("features", "format"):  # what a checkpoint from before version 2 lacks
        ck.pop(k)
    ck["config"].pop("features")
    torch.save(ck, path)
    model, ckpt = load_checkpoint(path, "cpu")
    assert ckpt["features"] == 1 and model.local[0].in_features == D_IN
    res = predict([path], tiny_dataset, tmp_path / "sub", split="train", device="cpu",
                  points=256, per_frame=5)
    assert res["frames"]["suction_25mm"] > 0
    assert check_submission(tmp_path / "sub", tiny_dataset).ok


def test_cli_train_and_predict_choose_per_frame(tiny_dataset, tmp_path, capsys):
    for name in ("robotiq_2f140", "suction_25mm"):
        assert main(["train", "--data", str(tiny_dataset), "--end-effector", name, "--out",
                     str(tmp_path / name), "--epochs", "1", "--points", "128", "--batch", "2",
                     "--workers", "0", "--width", "8", "--device", "cpu"]) == 0
    assert main(["predict", str(tmp_path / "robotiq_2f140" / "model.pt"),
                 str(tmp_path / "suction_25mm" / "model.pt"), "--data", str(tiny_dataset),
                 "--out", str(tmp_path / "sub"), "--split", "train", "--points", "256",
                 "--per-frame", "5", "--device", "cpu"]) == 0
    assert "selection.json" in capsys.readouterr().out
    sel = json.loads((tmp_path / "sub" / "selection.json").read_text())
    sub = list_submission(tmp_path / "sub")
    best = {}
    for ee, frames in sub.items():
        for (scene, frame), f in frames.items():
            rows = np.load(f)
            top = rows[:, 0].max() if len(rows) else -1
            if top > best.get(f"{scene}/{frame}", (-2, ""))[0]:
                best[f"{scene}/{frame}"] = (top, ee)
    assert sel == {k: v[1] for k, v in best.items()}


def _down_camera() -> np.ndarray:
    """T_world_camera 1 m above the origin looking down (camera z = world −z)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    return T


def test_cloud_check_on_a_box_by_the_gripper_geometry():
    """A 4 x 10 x 6 cm box on the ground, seen as points (its surface and the ground around
    it): the Fetch closing across its 4 cm from above passes; shifted so a finger lands on
    the box, too deep (fingertips below the ground), closing across the 10 cm side (wider than
    the opening: the fingers sit on the top face), or over empty ground (no points between the
    pads) it fails. The same poses as the stored analytic check sees them agree."""
    import trimesh

    from simmees.assets.end_effectors import get_end_effector
    from simmees.generation.analytic.collision import check_gripper_collision
    from simmees.generation.analytic.geometry import SceneGeometry
    from simmees.learning.cloud_check import CloudGraspCheck

    box = trimesh.creation.box((0.04, 0.10, 0.06))
    box.apply_translation([0, 0, 0.03])
    rng = np.random.default_rng(0)
    ground = np.column_stack([rng.uniform(-0.3, 0.3, (6000, 2)), np.zeros(6000)])
    ground = ground[(np.abs(ground[:, 0]) > 0.021) | (np.abs(ground[:, 1]) > 0.051)]
    world = np.concatenate([trimesh.sample.sample_surface(box, 6000, seed=0)[0], ground])
    cam = _down_camera()
    pts_cam = (world - cam[:3, 3]) @ cam[:3, :3]

    def grasp(origin, closing=(1.0, 0.0, 0.0)):
        T = np.eye(4)
        T[:3, 0], T[:3, 1] = [0, 0, -1], closing
        T[:3, 2] = np.cross(T[:3, 0], T[:3, 1])
        T[:3, 3] = origin
        return T

    ee = get_end_effector("fetch")
    poses = np.stack([grasp([0, 0, 0.06]), grasp([0.03, 0, 0.06]), grasp([0, 0, 0.06]),
                      grasp([0, 0, 0.06], (0.0, 1.0, 0.0)), grasp([0.3, 0.2, 0.06])])
    depths = np.array([0.02, 0.02, 0.09, 0.02, 0.02])
    want = [True, False, False, False, False]
    check = CloudGraspCheck(ee, pts_cam, cam)
    got = check.check(np.linalg.inv(cam)[None] @ poses, ee.spec.max_width, depths)
    assert got.tolist() == want
    geo = SceneGeometry([box])
    truth = check_gripper_collision(geo, ee, poses, ee.spec.max_width, depths,
                                    target_ids=np.ones(len(poses), int), min_points=5)
    assert truth.tolist() == want
    with pytest.raises(ValueError, match="suction"):
        CloudGraspCheck("suction_15mm", pts_cam, cam)


def test_predicted_jaw_rows_pass_the_cloud_check(tiny_dataset, tmp_path):
    """``predict`` (default ``cloud_check``): every parallel-jaw row passes
    :class:`CloudGraspCheck` on the frame's check cloud; with ``cloud_check=False`` rows are
    written unchecked (some of them fail it)."""
    from simmees.learning.cloud_check import CloudGraspCheck
    from simmees.learning.predict import CHECK_POINTS
    from simmees.learning.train import make_dataset

    cfg = TrainConfig(end_effector="fetch", points=256, batch=2, epochs=1, width=8, workers=0,
                      device="cpu")
    path = train(tiny_dataset, tmp_path / "fetch", cfg)
    predict([path], tiny_dataset, tmp_path / "on", split="train", device="cpu", per_frame=10)
    predict([path], tiny_dataset, tmp_path / "off", split="train", device="cpu", per_frame=10,
            cloud_check=False)
    dense = make_dataset(tiny_dataset, "fetch", "train", CHECK_POINTS, seed=0)
    on, off = list_submission(tmp_path / "on")["fetch"], list_submission(tmp_path / "off")["fetch"]
    passed = {"on": [], "off": []}
    for i in range(len(dense)):
        m = dense.meta(i)
        seen = dense[i]
        check = CloudGraspCheck("fetch", seen["points"], seen["cam_pose"])
        for name, files in (("on", on), ("off", off)):
            rows = np.load(files[(m["scene_id"], m["frame_id"])])
            T = np.tile(np.eye(4), (len(rows), 1, 1))
            T[:, :3, :3], T[:, :3, 3] = rows[:, 4:13].reshape(-1, 3, 3), rows[:, 13:16]
            passed[name] += check.check(T, rows[:, 1], rows[:, 3]).tolist()
    assert passed["on"] and all(passed["on"])
    assert len(passed["off"]) > len(passed["on"]) and not all(passed["off"])


def _depth_of(geometry, cam: np.ndarray, size: int = 240, f: float = 400.0):
    """(z-depth image (size, size) float32, K) of ``geometry`` seen from ``cam``
    (T_world_camera), by one ray per pixel; 0 where a ray misses."""
    from simmees.pinhole import pixel_rays

    K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]])
    v, u = np.mgrid[0:size, 0:size]
    rays = pixel_rays(K, v.ravel(), u.ravel())
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    t, _, _ = geometry.cast_rays_raw(np.broadcast_to(cam[:3, 3], rays.shape),
                                     rays @ cam[:3, :3].T)
    depth = np.where(np.isfinite(t), t * rays[:, 2], 0.0)
    return depth.reshape(size, size).astype(np.float32), K


@pytest.mark.parametrize("approach", ["swept", "ring_rays"])
def test_depth_seal_check_on_boxes_by_the_cup_geometry(approach):
    """A 12 x 12 x 10 cm box on the ground with a 4 x 4 cm column 30 cm tall against its +x
    side, seen in one depth image from 1 m above: a cup centred on the box's top seals; its lip
    over the box's edge, on the ground, or with its normal 30 degrees off the face it does not;
    tilted 5 degrees toward the column (a seal on the flat top, but the lip ring's rays up the
    normal hit the column's face, seen at a grazing angle) it does not; tilted away from it, it
    does; the 2.5 cm cup does not fit the column's 4 cm top, the 1.5 cm cup does. The
    analytic checks on the boxes' meshes give the same verdicts, with either approach check
    (``SealConfig.approach_check``: the depth check runs the one it is given)."""
    import trimesh

    from simmees.assets.end_effectors import get_end_effector
    from simmees.config import SealConfig
    from simmees.generation.analytic.collision import check_cup_approach
    from simmees.generation.analytic.geometry import SceneGeometry
    from simmees.generation.analytic.seal import SpiderWebSeal
    from simmees.learning.seal_check import DepthSealCheck

    big = trimesh.creation.box((0.12, 0.12, 0.10))
    big.apply_translation([0, 0, 0.05])
    column = trimesh.creation.box((0.04, 0.04, 0.30))
    column.apply_translation([0.08, 0, 0.15])
    geo = SceneGeometry([big, column])
    cam = _down_camera()
    depth, K = _depth_of(geo, cam)
    a, b = np.radians(30), np.radians(5)
    up, tilt = [0, 0, 1.0], [np.sin(a), 0, np.cos(a)]
    toward, away = [np.sin(b), 0, np.cos(b)], [-np.sin(b), 0, np.cos(b)]
    cases = {  # cup: (contacts (world), outward normals, target instances, expected)
        "suction_15mm": ([[-0.02, 0, 0.1], [-0.05, 0.02, 0.1], [-0.2, 0.15, 0], [-0.02, 0, 0.1],
                          [0.04, 0, 0.1], [-0.03, 0.03, 0.1], [0.08, 0, 0.3]],
                         [up, up, up, tilt, toward, away, up], [1, 1, 0, 1, 1, 1, 2],
                         [True, False, False, False, False, True, True]),
        "suction_25mm": ([[-0.02, 0, 0.1], [0.08, 0, 0.3]], [up, up], [1, 2], [True, False]),
    }
    seal = SealConfig(approach_check=approach)
    Tcw = np.linalg.inv(cam)
    for name, (p, n, target, want) in cases.items():
        ee = get_end_effector(name)
        p, n = np.asarray(p, float), np.asarray(n, float)
        truth = check_cup_approach(geo, ee, p, n, seal)
        truth &= SpiderWebSeal(ee).diagnose(geo, p, n, np.asarray(target)).ok
        assert truth.tolist() == want, name
        check = DepthSealCheck(name, depth, K, cam, seal=seal)
        got = check.check(p @ Tcw[:3, :3].T + Tcw[:3, 3], n @ Tcw[:3, :3].T)
        assert got.tolist() == want, name
    with pytest.raises(ValueError, match="parallel jaw"):
        DepthSealCheck("fetch", depth, K, cam)


def test_predicted_cup_rows_pass_the_depth_seal_check(tiny_dataset, tmp_path):
    """``predict`` (default ``cloud_check``): every cup row passes :class:`DepthSealCheck` on
    its frame's depth image; with ``cloud_check=False`` the best-scored points are written
    unchecked (some of them fail it)."""
    from simmees.datasets import SimMEESFrames
    from simmees.learning.seal_check import DepthSealCheck

    cfg = TrainConfig(end_effector="suction_25mm", points=256, batch=2, epochs=1, width=8,
                      workers=0, device="cpu")
    path = train(tiny_dataset, tmp_path / "cup", cfg)
    for name, on in (("on", True), ("off", False)):
        predict([path], tiny_dataset, tmp_path / name, split="train", device="cpu",
                per_frame=10, cloud_check=on)
    frames = SimMEESFrames(tiny_dataset, "train", keys=("depth", "K", "cam_pose"))
    passed = {"on": [], "off": []}
    for name in passed:
        files = list_submission(tmp_path / name)["suction_25mm"]
        for i in range(len(frames)):
            fr = frames[i]
            rows = np.load(files[frames.locate(i)])
            check = DepthSealCheck("suction_25mm", fr["depth"], fr["K"], fr["cam_pose"])
            passed[name] += check.check(rows[:, 4:7], rows[:, 1:4]).tolist()
    assert passed["on"] and all(passed["on"])
    assert len(passed["off"]) > len(passed["on"]) and not all(passed["off"])


def test_selection_calibrated_on_verdicts_prefers_what_succeeds(tmp_path):
    """Platt scaling on verdicts: fetch rows scored ~0.05 that succeed 4 in 5 times and cup rows
    scored ~0.5 that succeed 1 in 5: the raw top score picks the cup on every frame, the
    calibrated one the gripper; the fit recovers the success rates; no rows is an error."""
    from simmees.eval.submission import write_frame
    from simmees.learning.selection import calibrated, fit_calibration, select

    rng = np.random.default_rng(0)
    frames = []
    for f in range(40):
        for ee, s, p in (("fetch", 0.05, 0.8), ("suction_15mm", 0.5, 0.2)):
            scores = np.clip(s + rng.normal(0, 0.01, 10), 1e-3, 1 - 1e-3)
            frames.append({"scene": 0, "frame": f, "end_effector": ee,
                           "scores": scores.tolist(), "success": (rng.random(10) < p).tolist()})
    cal = fit_calibration({"frames": frames})
    assert calibrated(0.05, cal["fetch"]) == pytest.approx(0.8, abs=0.08)
    assert calibrated(0.5, cal["suction_15mm"]) == pytest.approx(0.2, abs=0.08)
    assert cal["fetch"]["rows"] == 400
    sub = tmp_path / "sub"
    for f in range(3):
        write_frame(sub, "fetch", 7, f, np.tile(np.r_[0.06, np.zeros(16)], (2, 1)))
        write_frame(sub, "suction_15mm", 7, f, np.tile(np.r_[0.4, np.zeros(7)], (2, 1)))
    assert set(select(sub, {}).values()) == {"suction_15mm"}
    assert select(sub, cal) == {f"7/{f}": "fetch" for f in range(3)}
    with pytest.raises(ValueError, match="no scored rows"):
        fit_calibration({"frames": []})


class _Payload:
    """Stands in for an object a malicious checkpoint would unpickle."""


def test_a_checkpoint_that_holds_more_than_tensors_and_values_is_not_loaded(tmp_path):
    """Checkpoints are read with ``weights_only=True`` (before: ``False``, so loading a
    downloaded or submitted file could run code): one holding an arbitrary object is refused
    with the path named; the shipped ones load."""
    from simmees.learning.pretrained import PRETRAINED_DIR

    bad = tmp_path / "model.pt"
    torch.save({"state_dict": {}, "config": {}, "classes": {}, "extra": _Payload()}, bad)
    with pytest.raises(ValueError, match="not a simmees checkpoint of tensors"):
        load_checkpoint(bad, "cpu")
    torch.save({"weights": torch.zeros(2)}, bad)
    with pytest.raises(ValueError, match="expected a dict with state_dict"):
        load_checkpoint(bad, "cpu")
    with pytest.raises(FileNotFoundError, match="simmees train"):
        load_checkpoint(tmp_path / "missing.pt", "cpu")
    model, ckpt = load_checkpoint(PRETRAINED_DIR / "fetch.pt", "cpu")
    assert ckpt["config"]["end_effector"] == "fetch"
