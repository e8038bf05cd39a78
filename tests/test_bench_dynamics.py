"""The dynamics benchmark's noise-floor perturbation (benchmarks/bench_dynamics.py)."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_dynamics  # noqa: E402


def test_noise_shift_moves_every_pose_by_the_shift_and_keeps_its_rotation() -> None:
    rng = np.random.default_rng(3)
    poses = np.tile(np.eye(4), (50, 1, 1))
    poses[:, :3, 3] = rng.normal(size=(50, 3))
    poses[:, :3, :3] = np.linalg.qr(rng.normal(size=(50, 3, 3)))[0]
    moved = bench_dynamics.shift_poses(poses, 1e-6, np.random.default_rng(0))
    d = moved[:, :3, 3] - poses[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1e-6, rtol=1e-6)
    np.testing.assert_array_equal(moved[:, :3, :3], poses[:, :3, :3])
    np.testing.assert_array_equal(moved[:, 3], poses[:, 3])
    assert np.abs(d / 1e-6).mean(axis=0).min() > 0.3      # directions spread over the sphere
    again = bench_dynamics.shift_poses(poses, 1e-6, np.random.default_rng(0))
    np.testing.assert_array_equal(moved, again)           # reproducible from the generator
    assert not np.shares_memory(moved, poses)
