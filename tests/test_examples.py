"""The learned suction baseline (examples/train_suction.py) on the tiny generated dataset."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from simmees.eval.submission import check_submission, list_submission

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_suction.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("train_suction", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sample(points, success, cand):
    n = len(points)
    return {"points": np.asarray(points, np.float32),
            "normals": np.tile(np.float32([0, 0, -1]), (n, 1)),
            "colors": np.zeros((n, 3), np.float32),
            "cam_pose": np.diag([1.0, -1.0, -1.0, 1.0]).astype(np.float32),  # z_world = -z_cam
            "suction_points": np.asarray(cand, np.float32),
            "suction_success": np.asarray(success, np.int8)}


def test_point_targets_come_from_nearby_candidates(example):
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(-0.1, 0.1, (40, 3)) * [1, 1, 0] - [0, 0, 0.05],
                          [[0, 0, -0.05], [0.3, 0, -0.05], [0.05, 0, -0.05], [0, 0.3, -0.001]]])
    cand = [[0, 0, -0.05], [0.3, 0, -0.05], [0, 0.3, -0.001]]
    s = example.SuctionFeatures(label_radius=0.005)(_sample(pts, [1, 0, 1], cand), rng)
    t = s["point_target"]
    assert s["point_features"].shape == (len(pts), example.D_IN)
    assert np.isfinite(s["point_features"]).all()
    assert t[40] == 1 and t[41] == 0          # on a success / on a failure
    assert t[42] == -1                        # 5 cm from any candidate: unknown, not a failure
    assert t[43] == -1                        # the ground (world z < 4 mm) is never labelled


def test_nms_keeps_distinct_best_points(example):
    pts = np.array([[0, 0, 0], [0.01, 0, 0], [0.05, 0, 0], [0.051, 0, 0]], float)
    keep = example.nms_order(pts, np.array([0.9, 0.95, 0.1, 0.5]), 0.02, 10)
    assert keep.tolist() == [1, 3]
    assert example.nms_order(pts, np.array([0.9, 0.95, 0.1, 0.5]), 0.02, 1).tolist() == [1]


def test_trains_and_writes_a_valid_submission(example, tiny_dataset, tmp_path):
    args = argparse.Namespace(data=str(tiny_dataset), cup="suction_15mm", split="train",
                              points=512, eval_points=1024, per_frame=20, batch=2, lr=2e-3,
                              epochs=2, minutes=2.0, seed=0, label_radius=0.01)
    model = example.train(args)
    n = example.predict(model, args, tmp_path / "sub")
    assert n > 0
    rep = check_submission(tmp_path / "sub", tiny_dataset)
    assert rep.ok, rep.problems
    frames = list_submission(tmp_path / "sub")["suction_15mm"]
    assert len(frames) == n
    rows = np.load(next(iter(frames.values())))
    assert rows.shape[1] == 8 and 0 < len(rows) <= 20
