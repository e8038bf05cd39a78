"""Cluttered scenes: draws follow the config, settled piles are physical, and deterministic."""

import json
import subprocess
import sys

import numpy as np
import open3d as o3d
import pybullet as pb
import pytest

from simmees.config import SceneConfig, config_to_dict
from simmees.generation import physics
from simmees.generation.scene import Scene, build_world, generate_scene
from simmees.generation.scene.world import object_mass


def _cfg(**kw) -> SceneConfig:
    cfg = SceneConfig()
    for k, v in kw.items():
        setattr(cfg, k, v)
    return cfg


@pytest.fixture(scope="module")
def pile(builtin_library):
    """A full 20-object pile (the paper's maximum)."""
    return generate_scene(builtin_library, 5, 2024, _cfg(min_objects=20, max_objects=20))


def test_draws_follow_the_config(builtin_library, pile):
    cfg = SceneConfig()
    assert pile.num_instances + len(pile.removed) == 20
    assert [i.instance_id for i in pile.instances] == list(range(1, pile.num_instances + 1))
    for inst in pile.instances:
        asset = builtin_library[inst.object_id]
        assert asset.name == inst.name and asset.level == inst.level
        assert cfg.scale_range[0] <= inst.scale <= cfg.scale_range[1]
        assert 0.0 <= inst.friction <= cfg.friction_range[1]
        assert inst.mass == pytest.approx(object_mass(asset, inst.scale))
        assert inst.category_id == builtin_library.category_id(inst.category)
        R = inst.pose[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    for r in pile.removed:
        assert r["reason"] in {"left_workspace", "fell_through_ground", "not_at_rest"}


def test_settled_pile_is_at_rest_above_ground_and_not_interpenetrating(builtin_library, pile):
    assert pile.num_instances >= 15, pile.removed
    meshes = pile.instance_meshes(builtin_library)
    lowest = min(float(m.vertices[:, 2].min()) for m in meshes)
    # Bullet's contacts are soft: a body pressed by the pile sinks a little (measured with the
    # merged collision shapes: a 33 g random blob, exact convex pieces, 2.3 mm); one that fell
    # through is metres below
    assert lowest >= -0.003, f"a mesh is {-lowest * 1000:.1f} mm below the ground"

    # at rest: the rebuilt world does not move over half a second
    client, _ = physics.connect()
    try:
        world = build_world(client, pile, builtin_library)
        world.step(120)
        after = world.poses()
        speeds = world.velocities()
    finally:
        physics.disconnect(client)
    for inst in pile.instances:
        drift = np.linalg.norm(after[inst.instance_id][:3, 3] - inst.pose[:3, 3])
        # "at rest" is the settle criterion's: |v| < rest_linear_velocity (1 cm/s), i.e. < 5 mm
        # over these 0.5 s (a 33 g blob under a 1.5 kg book creeps ~3 mm after the rebuild)
        assert drift < 0.005, f"instance {inst.instance_id} ({inst.name}) drifted {drift:.4f} m"
        lin, ang = speeds[inst.instance_id]
        assert lin < 0.02 and ang < 0.5

    # true meshes interpenetrate by at most 3 mm (signed distance of A's surface samples in B)
    rng = np.random.default_rng(0)
    worst = 0.0
    for a in range(len(meshes)):
        for b in range(len(meshes)):
            ma, mb = meshes[a], meshes[b]
            if a == b or not mb.is_watertight:
                continue
            lo = np.maximum(ma.bounds[0], mb.bounds[0])
            hi = np.minimum(ma.bounds[1], mb.bounds[1])
            if np.any(lo > hi):
                continue
            pts, _ = ma.sample(3000, return_index=True, seed=int(rng.integers(1 << 31))), None
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3d.core.Tensor(mb.vertices.astype(np.float32)),
                o3d.core.Tensor(mb.faces.astype(np.uint32)),
            )
            sd = scene.compute_signed_distance(o3d.core.Tensor(pts[0].astype(np.float32))).numpy()
            worst = max(worst, float(-sd.min()))
    assert worst <= 0.003, f"true meshes interpenetrate by {worst * 1000:.1f} mm"


def test_dict_round_trip_and_rebuild(builtin_library, pile):
    back = Scene.from_dict(json.loads(json.dumps(pile.to_dict())))
    np.testing.assert_array_equal(back.poses, pile.poses)
    assert [i.name for i in back.instances] == [i.name for i in pile.instances]
    client, _ = physics.connect()
    try:
        world = build_world(client, back, builtin_library)
        for inst in back.instances:
            pos, _ = pb.getBasePositionAndOrientation(world.bodies[inst.instance_id],
                                                      physicsClientId=client)
            np.testing.assert_allclose(pos, inst.pose[:3, 3], atol=1e-9)
    finally:
        physics.disconnect(client)


_CHILD = """
import json, sys
from simmees.assets import ObjectLibrary
from simmees.config import SceneConfig, config_from_dict
from simmees.generation.scene import generate_scene
cfg = SceneConfig(**{k: tuple(v) if isinstance(v, list) else v
                     for k, v in json.loads(sys.argv[1]).items()})
scene = generate_scene(ObjectLibrary.builtin(), 9, 31, cfg)
print(json.dumps([i.pose.tolist() for i in scene.instances]))
"""


def test_bit_identical_in_two_processes(builtin_library):
    cfg = _cfg(min_objects=6, max_objects=6)
    here = generate_scene(builtin_library, 9, 31, cfg)
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(config_to_dict(cfg))],
        capture_output=True, text=True, check=True,
    )
    there = np.asarray(json.loads(out.stdout.strip().splitlines()[-1]), dtype=np.float64)
    assert there.shape == here.poses.shape
    assert np.array_equal(there, here.poses), "settled poses differ between processes"


def test_same_seed_same_scene_other_seed_other_scene(builtin_library):
    cfg = _cfg(min_objects=3, max_objects=3)
    a = generate_scene(builtin_library, 1, 5, cfg)
    b = generate_scene(builtin_library, 1, 5, cfg)
    c = generate_scene(builtin_library, 2, 5, cfg)
    assert np.array_equal(a.poses, b.poses)
    assert [i.name for i in a.instances] != [i.name for i in c.instances] or not np.array_equal(
        a.poses, c.poses
    )


def test_objects_leaving_the_workspace_are_removed_and_recorded(builtin_library):
    cfg = _cfg(min_objects=2, max_objects=2, drop_xy_range=(0.6, 0.7))
    scene = generate_scene(builtin_library, 0, 0, cfg)
    assert scene.num_instances == 0
    assert [r["reason"] for r in scene.removed] == ["left_workspace"] * 2


def test_bad_inputs_raise_clear_errors(builtin_library):
    with pytest.raises(ValueError, match="min_objects <= max_objects"):
        generate_scene(builtin_library, 0, 0, _cfg(min_objects=5, max_objects=2))
    with pytest.raises(ValueError, match=">= 0"):
        generate_scene(builtin_library, -1, 0, SceneConfig())
    scene = generate_scene(builtin_library, 0, 0, _cfg(min_objects=1, max_objects=1))
    scene.library_fingerprint = "0" * 16
    with pytest.raises(ValueError, match="load the library the dataset was made with"):
        scene.instance_meshes(builtin_library)


def test_repeated_object_at_another_scale_collides_at_its_own_scale():
    """pybullet caches some meshes by file name: each copy of an object present twice at different
    scales gets the collision shape (AABB) it gets alone, and its own mass and inertia."""
    from test_frames import repeated_scene

    scene, lib = repeated_scene()
    for inst in scene.instances:  # the masses a drop would give
        inst.mass = object_mass(lib[inst.object_id], inst.scale)
    client = physics.connect(egl=False)[0]
    try:
        together = build_world(client, scene, lib)
        boxes = {i: np.subtract(*pb.getAABB(b, physicsClientId=client)[::-1])
                 for i, b in together.bodies.items()}
        dyn = {i: pb.getDynamicsInfo(b, -1, physicsClientId=client)
               for i, b in together.bodies.items()}
        for inst in scene.instances:
            alone = build_world(client, scene, lib, bodies_for=[inst.instance_id])
            body = alone.bodies[inst.instance_id]
            ext = np.subtract(*pb.getAABB(body, physicsClientId=client)[::-1])
            np.testing.assert_allclose(boxes[inst.instance_id], ext, atol=1e-6)
            info = pb.getDynamicsInfo(body, -1, physicsClientId=client)
            np.testing.assert_allclose(dyn[inst.instance_id][0], info[0])
            np.testing.assert_allclose(dyn[inst.instance_id][2], info[2], rtol=1e-9)
        small, big = scene.instances[0], scene.instances[1]  # one box at 1.0 and at 1.6
        assert big.mass == pytest.approx(small.mass * 1.6**3)
        assert dyn[2][2][0] == pytest.approx(dyn[1][2][0] * 1.6**5, rel=1e-6)
    finally:
        physics.disconnect(client)
