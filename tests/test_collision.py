"""Gripper / cup collision against the static twin, closing region, per-scene analysis."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simmees.assets.end_effectors import get_end_effector
from simmees.config import Config
from simmees.generation.analytic.collision import (
    check_closing_region,
    check_gripper_collision,
    check_suction_approach,
    check_suction_approach_rays,
    closing_region_counts,
)
from simmees.generation.analytic.geometry import SceneGeometry
from simmees.generation.analytic.verdicts import analyze_scene

FETCH = get_end_effector("fetch")
ROBOTIQ = get_end_effector("robotiq_2f140")
CUP = get_end_effector("suction_15mm")


def top_down(x, y, z, yaw=0.0):
    """T_world_grasp approaching straight down (x = −z_world), closing along rotated y."""
    c, s = np.cos(yaw), np.sin(yaw)
    ax, cl = np.array([0.0, 0.0, -1.0]), np.array([-s, c, 0.0])
    T = np.eye(4)
    T[:3, :3] = np.stack([ax, cl, np.cross(ax, cl)], axis=1)
    T[:3, 3] = [x, y, z]
    return T


def block(size, centre):
    m = trimesh.creation.box(size)
    m.apply_translation(centre)
    return m


def test_inside_collides_and_5cm_away_is_free():
    big = block((0.4, 0.4, 0.4), (0, 0, 0.2))
    small = block((0.04, 0.04, 0.04), (0.6, 0, 0.02))
    g = SceneGeometry.from_meshes([big, small])
    poses = np.stack([
        top_down(0, 0, 0.2),  # wholly inside the big block (no triangle crossed)
        top_down(0.6, 0.0, 0.02),  # fingers straddle the small block, palm over it
        top_down(0.6, 0.0, 0.0),  # fingertips 2 cm into the ground (depth 0.02)
        top_down(0.6, 0.046, 0.02),  # the right finger inside the small block
        top_down(0.6, 0.046 + 0.05, 0.02),  # the same, 5 cm further away
    ])
    depths = [0.0, 0.0, 0.02, 0.0, 0.0]
    free = check_gripper_collision(g, FETCH, poses, depths=depths)
    assert free.tolist() == [False, True, False, False, True]
    assert check_gripper_collision(g, FETCH, poses, depths=depths, primitive=True).tolist() == [
        False, True, False, False, True]


def test_width_and_tolerance():
    g = SceneGeometry.from_meshes([block((0.04, 0.04, 0.04), (0, 0, 0.02))])
    T = top_down(0, 0, 0.04)
    ok = check_gripper_collision(g, FETCH, np.stack([T] * 3), widths=[0.07, 0.03, 0.0396],
                                 depths=0.02)
    assert ok.tolist() == [True, False, True]  # 0.2 mm graze < 0.5 mm tolerance
    assert not check_gripper_collision(g, FETCH, T[None], widths=0.0396, depths=0.02,
                                       tolerance=0.0)[0]


def test_primitive_misses_what_only_the_real_mesh_touches():
    T = top_down(0, 0, 0.3)
    real = ROBOTIQ.mesh(depth=0.02)
    prim = ROBOTIQ.primitive_mesh(depth=0.02)
    knuckle = ROBOTIQ.convex_parts(depth=0.02)["left_finger"][-1]  # linkage envelope
    p_local = knuckle.vertices.mean(axis=0)
    assert real.contains([p_local])[0] and not prim.contains([p_local])[0]
    p_world = T[:3, :3] @ p_local + T[:3, 3]
    g = SceneGeometry.from_meshes([block((0.004, 0.004, 0.004), p_world)], ground=False)
    assert not check_gripper_collision(g, ROBOTIQ, T[None], depths=0.02)[0]
    assert check_gripper_collision(g, ROBOTIQ, T[None], depths=0.02, primitive=True)[0]


def test_closing_region_needs_the_target_between_the_fingers():
    g = SceneGeometry.from_meshes([block((0.03, 0.03, 0.05), (0, 0, 0.025)),
                                   block((0.03, 0.03, 0.05), (0.3, 0, 0.025))])
    poses = np.stack([top_down(0, 0, 0.05), top_down(0.15, 0, 0.05), top_down(0, 0, 0.05)])
    counts = closing_region_counts(g, FETCH, poses, [1, 1, 2], depths=0.03)
    assert counts[0] >= 10 and counts[1] == 0 and counts[2] == 0
    ok = check_closing_region(g, FETCH, poses, [1, 1, 2], depths=0.03, min_points=10)
    assert ok.tolist() == [True, False, False]
    both = check_gripper_collision(g, FETCH, poses, depths=0.03, target_ids=[1, 1, 2])
    assert both.tolist() == [True, False, False]



def test_mid_cube_closing_check_is_the_authors_middle_box():
    """The faithful configuration's check (the authors' code: a 1 cm cube in the middle of the
    fingers must meet an object): a grasp reaching 1 cm past the top of a block passes the
    pads check but not the cube (half the Fetch's 6 cm fingers behind the tips is 2 cm above
    the block); reaching 5 cm it passes both — the cube then lies inside the 3 cm block, where
    no surface sample is, so the containment test decides; a 6 mm plate standing between the
    fingers passes through the samples inside the cube; no target, no pass."""
    g = SceneGeometry.from_meshes([block((0.03, 0.03, 0.05), (0, 0, 0.025)),
                                   block((0.006, 0.04, 0.06), (0.3, 0, 0.03))])
    # origin on the block's top face; fingertips reach `depth` below it
    poses = np.stack([top_down(0, 0, 0.05), top_down(0, 0, 0.05),
                      top_down(0.3, 0, 0.06, yaw=np.pi / 2), top_down(0.15, 0, 0.05)])
    targets, depths = [1, 1, 2, 1], np.array([0.01, 0.05, 0.05, 0.05])
    pads = check_closing_region(g, FETCH, poses, targets, depths=depths, min_points=10)
    cube = check_closing_region(g, FETCH, poses, targets, depths=depths, mode="mid_cube")
    assert pads.tolist() == [True, True, True, False]
    assert cube.tolist() == [False, True, True, False]
    inside = closing_region_counts(g, FETCH, poses, targets, depths=depths, cube=0.01)
    assert inside[1] == 0 and inside[2] > 0  # the block's cube is decided by containment
    with pytest.raises(ValueError, match="unknown closing check"):
        check_closing_region(g, FETCH, poses, targets, depths=depths, mode="box")


def test_suction_approach():
    slab = block((0.1, 0.1, 0.03), (0, 0, 0.015))
    roof = block((0.1, 0.1, 0.01), (0.3, 0, 0.205))  # above the shaft, in the approach path
    floor = block((0.1, 0.1, 0.03), (0.3, 0, 0.015))
    wall = block((0.01, 0.1, 0.1), (-0.06, 0.3, 0.05))
    floor2 = block((0.1, 0.1, 0.03), (0, 0.3, 0.015))
    g = SceneGeometry.from_meshes([slab, roof, floor, wall, floor2])
    pts = np.array([[0, 0, 0.03], [0.3, 0, 0.03], [-0.045, 0.3, 0.03], [-0.02, 0.3, 0.03]])
    up = np.repeat([[0.0, 0.0, 1.0]], 4, axis=0)
    ok = check_suction_approach(g, CUP, pts, up, clearance=0.10)
    assert ok.tolist() == [True, False, False, True]
    assert check_suction_approach(g, CUP, pts[1:2], up[1:2], clearance=0.02)[0]


def test_suction_approach_rays_look_along_the_lip_only():
    """The authors' check (faithful configuration): rays along the normal from the lip ring.
    A roof within the clearance stops both checks; a thin pole inside the lip, clear of every
    ray, stops only the swept cup and shaft; so does a roof beyond the rays' clearance that
    the 12 cm shaft would still meet; nothing above stops neither."""
    r = CUP.spec.cup_radius
    plates = [block((0.1, 0.1, 0.03), (x, 0, 0.015)) for x in (0.0, 0.3, 0.6, 0.9)]
    roof = block((0.1, 0.1, 0.01), (0.0, 0, 0.09))           # 6 cm above the contact
    pole = block((0.003, 0.003, 0.06), (0.3 + 0.4 * r, 0, 0.06))  # inside the lip ring
    far_roof = block((0.1, 0.1, 0.01), (0.6, 0, 0.20))        # 17 cm above: past the rays
    g = SceneGeometry.from_meshes([*plates, roof, pole, far_roof])
    pts = np.array([[0.0, 0, 0.03], [0.3, 0, 0.03], [0.6, 0, 0.03], [0.9, 0, 0.03]])
    up = np.repeat([[0.0, 0.0, 1.0]], 4, axis=0)
    rays = check_suction_approach_rays(g, CUP, pts, up, clearance=0.10)
    swept = check_suction_approach(g, CUP, pts, up, clearance=0.10)
    assert rays.tolist() == [False, True, True, True]
    assert swept.tolist() == [False, False, False, True]
    # a longer clearance reaches the far roof; normals are normalised
    assert not check_suction_approach_rays(g, CUP, pts[2:3], up[2:3], clearance=0.2)[0]
    assert check_suction_approach_rays(g, CUP, pts[3:], 5 * up[3:], clearance=0.2)[0]
    assert check_suction_approach_rays(g, CUP, pts[:0], up[:0]).shape == (0,)
    with pytest.raises(ValueError, match="parallel jaw"):
        check_suction_approach_rays(g, FETCH, pts, up)


def test_analyze_scene_keeps_every_stage():
    meshes = [block((0.12, 0.1, 0.03), (0, 0, 0.015)),
              trimesh.creation.icosphere(3, 0.03).apply_translation([0.12, 0, 0.03]),
              block((0.03, 0.03, 0.06), (-0.1, 0.08, 0.03))]
    g = SceneGeometry.from_meshes(meshes)
    pts, nrm, ids = [], [], []
    for i, m in enumerate(meshes):
        p, f = trimesh.sample.sample_surface(m, 1500, seed=i)
        keep = p[:, 2] > 1e-3
        pts.append(p[keep])
        nrm.append(m.face_normals[f][keep])
        ids.append(np.full(keep.sum(), i + 1))
    cfg = Config(ablations=True)
    cfg.candidates.grasp_points_per_object = 10
    cfg.candidates.suction_points_per_object = 40
    cfg.candidates.grasp_rotations, cfg.candidates.grasp_standoffs = 4, 2
    res = analyze_scene(g, np.concatenate(pts), np.concatenate(nrm), np.concatenate(ids), None,
                        cfg, np.random.default_rng(0))
    assert list(res) == cfg.end_effectors
    for name, r in res.items():
        n = len(r.candidates)
        assert n == (120 if "suction" in name else 3 * 10 * 4 * 2)
        for v in r.stages.values():
            assert v.dtype == np.int8 and v.shape == (n,) and set(np.unique(v)) <= {0, 1}
        assert 0 < r.passed.sum() < n
    s = res["suction_15mm"]
    assert s.stages["seal_dexnet"].sum() >= s.stages["seal"].sum()
    cfg.ablations = False
    res = analyze_scene(g, np.concatenate(pts), np.concatenate(nrm), np.concatenate(ids),
                        ["fetch"], cfg, np.random.default_rng(0))
    assert np.all(res["fetch"].stages["collision_primitive"] == -1)


def test_suction_rejected_by_gripper_checks():
    g = SceneGeometry.from_meshes([])
    with pytest.raises(ValueError, match="suction"):
        check_gripper_collision(g, CUP, np.eye(4)[None])
    with pytest.raises(ValueError, match="parallel jaw"):
        check_suction_approach(g, FETCH, np.zeros((1, 3)), np.array([[0, 0, 1.0]]))
