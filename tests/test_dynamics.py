"""Physical checks of the dynamics trials on purpose-built scenes (boxes, a pile, a plate)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from simmees.assets.end_effectors import get_end_effector
from simmees.assets.library import ObjectLibrary
from simmees.config import Config, DynamicsConfig
from simmees.generation.dynamics.trials import REASONS, simulate_grasps
from simmees.generation.scene import Scene, SceneInstance

BOX = (0.05, 0.05, 0.10)        # narrow box, 5 cm across: fits both parallel jaws
WIDE = (0.12, 0.12, 0.05)       # wider than the Fetch's 7.83 cm opening
PLATE = (0.30, 0.30, 0.02)


def _library() -> ObjectLibrary:
    return ObjectLibrary.from_meshes(
        [trimesh.creation.box(BOX), trimesh.creation.box(WIDE), trimesh.creation.box(PLATE)],
        names=["box", "wide", "plate"],
    )


LIB = _library()


def _inst(i: int, oid: int, mass: float, mu: float, z: float) -> SceneInstance:
    T = np.eye(4)
    T[2, 3] = z
    return SceneInstance(i, oid, f"o{i}", "custom", 1, 1, 1.0, mass, mu, T)


def _scene(*instances: SceneInstance) -> Scene:
    return Scene(0, 0, list(instances), LIB.fingerprint)


def _frame(x, y, p) -> np.ndarray:
    x, y = np.asarray(x, float), np.asarray(y, float)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, np.cross(x, y), p
    return T


def _top_down(z: float) -> np.ndarray:
    return _frame([0, 0, -1], [1, 0, 0], [0, 0, z])


def _tilted(T: np.ndarray, deg: float) -> np.ndarray:
    """``T`` rotated by ``deg`` about its own z axis (tilts the approach)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ R
    return out


LIGHT = _scene(_inst(1, 0, 0.3, 0.6, BOX[2] / 2))
TOP = BOX[2]                     # top face of the box on the ground


@pytest.mark.parametrize("cup", ["suction_15mm", "suction_25mm"])
def test_suction_light_box_top_face_succeeds(cup):
    r = simulate_grasps(LIGHT, LIB, cup, _top_down(TOP)[None], target_ids=[1])
    assert r.success[0], r.reason
    assert r.lift[0] >= 0.15
    assert r.max_force[0] < 20.0


def test_suction_heavy_box_breaks_on_force():
    heavy = _scene(_inst(1, 0, 3.0, 0.6, BOX[2] / 2))
    r = simulate_grasps(heavy, LIB, "suction_15mm", _top_down(TOP)[None], target_ids=[1])
    assert not r.success[0]
    assert r.reason[0] == "force"
    assert r.lift[0] < 0.05


def test_suction_tilted_cup_fails():
    poses = np.stack([_tilted(_top_down(TOP), 15.0), _tilted(_top_down(TOP), 3.0)])
    r = simulate_grasps(LIGHT, LIB, "suction_25mm", poses, target_ids=[1, 1])
    assert r.reason[0] == "tilt" and not r.success[0]
    assert r.success[1], r.reason[1]


# a box at the bottom of a pile: a 20 kg plate rests on it
PILE = _scene(_inst(1, 0, 0.3, 0.5, BOX[2] / 2), _inst(2, 2, 20.0, 0.5, BOX[2] + PLATE[2] / 2))
SIDE_SUCTION = _frame([-1, 0, 0], [0, 1, 0], [BOX[0] / 2, 0, 0.05])
SIDE_GRASP = _frame([1, 0, 0], [0, 1, 0], [0, 0, 0.05])


@pytest.mark.parametrize("ee, pose", [("suction_25mm", SIDE_SUCTION), ("fetch", SIDE_GRASP),
                                      ("robotiq_2f140", SIDE_GRASP)])
def test_bottom_of_pile_fails_in_clutter_succeeds_single(ee, pose):
    clutter = simulate_grasps(PILE, LIB, ee, pose[None], target_ids=[1], mode="clutter")
    single = simulate_grasps(PILE, LIB, ee, pose[None], target_ids=[1], mode="single")
    assert not clutter.success[0], clutter.reason
    assert single.success[0], single.reason


# a light box standing on a tall box: alone, it would fall 10 cm before the gripper arrives
STACK = _scene(_inst(1, 0, 0.3, 0.5, BOX[2] / 2), _inst(2, 0, 0.3, 0.5, 1.5 * BOX[2]))


@pytest.mark.parametrize("ee, pose", [
    ("suction_25mm", _top_down(2 * BOX[2])), ("fetch", _top_down(2 * BOX[2] - 0.02))])
def test_single_holds_a_stacked_target_until_grasped(ee, pose):
    single = simulate_grasps(STACK, LIB, ee, pose[None], target_ids=[2], mode="single")
    clutter = simulate_grasps(STACK, LIB, ee, pose[None], target_ids=[2], mode="clutter")
    assert single.success[0], single.reason
    assert clutter.success[0], clutter.reason
    assert single.lift[0] >= 0.15


@pytest.mark.parametrize("ee", ["fetch", "robotiq_2f140"])
def test_parallel_jaw_narrow_box_succeeds(ee):
    r = simulate_grasps(LIGHT, LIB, ee, _top_down(TOP - 0.02)[None], target_ids=[1])
    assert r.success[0], r.reason
    assert r.contacts[0].min() > 0 and r.lift[0] >= 0.15
    assert abs(r.width[0] - BOX[0]) < 0.01


def test_parallel_jaw_too_wide_fails():
    wide = _scene(_inst(1, 1, 0.3, 0.8, WIDE[2] / 2))
    r = simulate_grasps(wide, LIB, "fetch", _top_down(WIDE[2] - 0.015)[None], target_ids=[1])
    assert not r.success[0]
    assert r.lift[0] < 0.05


def test_parallel_jaw_frictionless_heavy_fails():
    slick = _scene(_inst(1, 0, 2.0, 0.0, BOX[2] / 2))
    r = simulate_grasps(slick, LIB, "fetch", _top_down(TOP - 0.02)[None], target_ids=[1])
    assert not r.success[0]
    assert r.reason[0] in ("dropped", "not_lifted", "empty")


def test_reasons_are_documented_and_fast_path_agrees():
    poses = np.stack([_top_down(TOP - 0.02), _tilted(_top_down(TOP - 0.02), 10.0)])
    fast = simulate_grasps(PILE, LIB, "fetch", poses, target_ids=[1, 1])
    full = simulate_grasps(PILE, LIB, "fetch", poses, target_ids=[1, 1],
                           config=DynamicsConfig(fast=False))
    assert set(fast.reason) | set(full.reason) <= set(REASONS)
    np.testing.assert_array_equal(fast.success, full.success)


def test_trials_independent_of_candidate_order():
    poses = np.stack([SIDE_GRASP, _top_down(TOP - 0.02), _tilted(SIDE_GRASP, 5.0)])
    for fast in (True, False):
        cfg = DynamicsConfig(fast=fast)
        a = simulate_grasps(PILE, LIB, "fetch", poses, target_ids=[1, 1, 1], config=cfg)
        b = simulate_grasps(PILE, LIB, "fetch", poses[::-1], target_ids=[1, 1, 1], config=cfg)
        one = simulate_grasps(PILE, LIB, "fetch", poses[1:2], target_ids=[1], config=cfg)
        np.testing.assert_array_equal(a.success, b.success[::-1])
        np.testing.assert_array_equal(a.lift, b.lift[::-1])
        np.testing.assert_array_equal(a.lift[1:2], one.lift)


def test_results_independent_of_order_with_freezing():
    """Trials on different targets freeze different objects; a frozen object's mass restore
    re-inserts it into Bullet's collision world. The same candidates in two orders must give
    identical per-candidate results (lift and slip bit for bit)."""
    spread = []
    for k, x in enumerate((0.0, 0.3, 0.6, 0.9)):
        inst = _inst(k + 1, 0, 0.3, 0.6, BOX[2] / 2)
        inst.pose[0, 3] = x
        spread.append(inst)
    scene = _scene(*spread)
    poses, ids = [], []
    for k, x in enumerate((0.0, 0.3, 0.6, 0.9)):
        for tilt in (0.0, 6.0):
            T = _tilted(_top_down(BOX[2] - 0.02), tilt)
            T[0, 3] = x
            poses.append(T)
            ids.append(k + 1)
    poses, ids = np.stack(poses), np.array(ids)
    order = np.array([5, 0, 7, 2, 6, 1, 4, 3])
    a = simulate_grasps(scene, LIB, "fetch", poses, target_ids=ids)
    b = simulate_grasps(scene, LIB, "fetch", poses[order], target_ids=ids[order])
    assert a.frozen.max() > 0
    for key in ("success", "reason", "lift", "slip", "contacts", "steps", "frozen"):
        np.testing.assert_array_equal(getattr(a, key)[order], getattr(b, key), err_msg=key)


_CHILD = """
import json, sys
sys.path.insert(0, {tests!r})
import numpy as np
import test_dynamics as t
r = t.simulate_grasps(t.PILE, t.LIB, {ee!r}, np.stack({poses!r}), target_ids=[1, 1])
print(json.dumps([r.success.tolist(), r.lift.tolist(), r.slip.tolist()]))
"""


@pytest.mark.parametrize("ee", ["fetch", "suction_25mm"])
def test_same_verdict_in_two_processes(ee):
    from pathlib import Path

    pose = SIDE_SUCTION if ee.startswith("suction") else SIDE_GRASP
    poses = [pose.tolist(), _tilted(pose, 4.0).tolist()]
    code = _CHILD.format(tests=str(Path(__file__).parent), ee=ee, poses=poses)
    outs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout.strip().splitlines()[-1] for _ in range(2)]
    assert json.loads(outs[0]) == json.loads(outs[1])


def test_full_config_is_accepted_and_chain_stays_dynamic():
    cfg = Config()
    cfg.dynamics.lift_duration = 0.6
    r = simulate_grasps(LIGHT, LIB, "suction_15mm", _top_down(TOP)[None], target_ids=[1],
                        config=cfg)
    assert r.success[0], r.reason
    assert r.extra["config"].lift_duration == 0.6
    # a three-high stack beside the target: the target touches box 2 only, box 3 is 2 hops away
    stack = _scene(_inst(1, 0, 0.3, 0.5, BOX[2] / 2), _inst(2, 2, 0.5, 0.5, BOX[2] + PLATE[2] / 2),
                   _inst(3, 0, 0.3, 0.5, BOX[2] + PLATE[2] + BOX[2] / 2))
    from simmees.generation.dynamics.freezing import FreezePlanner
    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene.world import build_world

    client, _ = connect()
    try:
        world = build_world(client, stack, LIB)
        planner = FreezePlanner(world, GripperBody(client, "fetch"), contact_depth=2)
        b = world.bodies
        assert planner.contact_chain(b[1]) == {b[1], b[2], b[3]}
        planner.contact_depth = 1
        assert planner.contact_chain(b[1]) == {b[1], b[2]}
    finally:
        disconnect(client)


def test_trial_cache_reuses_world_with_identical_results():
    from simmees.generation.dynamics.trials import TrialCache

    poses = np.stack([SIDE_GRASP, _top_down(TOP - 0.02), _tilted(SIDE_GRASP, 5.0)])
    ref = simulate_grasps(PILE, LIB, "fetch", poses, target_ids=[1, 1, 1])
    cache = TrialCache()
    try:
        a = simulate_grasps(PILE, LIB, "fetch", poses[:1], target_ids=[1], cache=cache)
        b = simulate_grasps(PILE, LIB, "fetch", poses[1:][::-1], target_ids=[1, 1], cache=cache)
        assert len(cache) == 1
        np.testing.assert_array_equal(np.concatenate([a.lift, b.lift[::-1]]), ref.lift)
        np.testing.assert_array_equal(np.concatenate([a.success, b.success[::-1]]), ref.success)
    finally:
        cache.close()


def test_path_samples_cover_the_path():
    """Every pose of a path lies within the returned half-interval bound of its nearer sample
    (for points within ``reach`` of the body origin)."""
    from scipy.spatial.transform import Rotation

    from simmees.generation.dynamics.freezing import path_samples

    rng = np.random.default_rng(0)
    n = 200
    poses = np.tile(np.eye(4), (n, 1, 1))
    t = np.linspace(0, 1, n)
    poses[:, :3, 3] = np.stack([0.1 * t, 0.05 * np.sin(8 * t), 0.2 * t**2], axis=1)
    poses[:, :3, :3] = Rotation.from_rotvec(np.stack([0.3 * np.sin(6 * t), 0.2 * t, 0 * t],
                                                     axis=1)).as_matrix()
    widths = np.linspace(0.08, 0.02, n)
    reach = 0.2
    samples = path_samples(poses, widths, reach, spacing=0.02)
    idx = [k for k, _ in samples]
    assert idx[0] == 0 and idx[-1] == n - 1 and len(idx) < n
    pts = rng.normal(size=(64, 3))
    pts *= reach / np.linalg.norm(pts, axis=1, keepdims=True)

    def moved(a, b):   # largest displacement of a point, finger travel included
        pa = pts @ poses[a][:3, :3].T + poses[a][:3, 3]
        pb_ = pts @ poses[b][:3, :3].T + poses[b][:3, 3]
        return np.linalg.norm(pa - pb_, axis=1).max() + abs(widths[a] - widths[b]) / 2

    for i in range(len(samples) - 1):
        (a, ha), (b, hb) = samples[i], samples[i + 1]
        for k in range(a, b + 1):
            assert min(moved(k, a) - ha, moved(k, b) - hb) <= 1e-12


def _trial_context(scene, ee="fetch", cfg=None):
    from simmees.generation.dynamics.context import TrialContext
    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect
    from simmees.generation.scene.world import build_world

    client, _ = connect()
    world = build_world(client, scene, LIB)
    gripper = GripperBody(client, ee)
    return client, TrialContext(world, gripper, scene, LIB, cfg or DynamicsConfig())


def test_swept_volume_rule_and_start_state_untouched():
    """The fast path keeps dynamic what the planned motion passes near (target carried up) and
    freezes what it does not; the distance queries (on unattached copies of the shapes) leave
    the trial start state exactly as it was."""
    import pybullet as pb

    from simmees.generation.dynamics.freezing import Sweep
    from simmees.generation.physics import disconnect

    far = _inst(2, 0, 0.3, 0.5, BOX[2] / 2)
    far.pose[0, 3] = 0.4                                 # 40 cm away: frozen
    beside = _inst(3, 0, 0.3, 0.5, BOX[2] / 2)
    beside.pose[1, 3] = BOX[1] + 0.009                   # 9 mm gap: no contact, within margin
    scene = _scene(_inst(1, 0, 0.3, 0.5, BOX[2] / 2), far, beside)
    client, ctx = _trial_context(scene, cfg=DynamicsConfig(warmup_duration=0.0))
    try:
        b = ctx.world.bodies
        assert ctx.planner.contact_chain(b[1]) == {b[1]} and not ctx.unsettled
        T = _top_down(BOX[2] - 0.02)
        top = T.copy()
        top[2, 3] += 0.2
        lift = np.stack([T + s * (top - T) for s in np.linspace(0, 1, 50)])
        sweeps = [Sweep(lift, np.full(50, 0.06), carried=True)]
        hits = ctx.planner.swept(b[1], T, sweeps)
        assert b[3] in hits and b[2] not in hits

        def state():
            bodies = (*b.values(), ctx.gripper.body)
            poses = [pb.getBasePositionAndOrientation(x, physicsClientId=client) for x in bodies]
            vels = [pb.getBaseVelocity(x, physicsClientId=client) for x in bodies]
            joints = pb.getJointStates(ctx.gripper.body, [0, 1], physicsClientId=client)
            return poses, vels, [j[:2] for j in joints]

        ctx.begin(b[1])
        plain = state()
        ctx.end()
        ctx.begin(b[1], sweeps, T)
        assert state() == plain
        assert b[2] in ctx.frozen and b[3] not in ctx.frozen
        ctx.end()
    finally:
        ctx.close()
        disconnect(client)


def test_jaws_that_miss_end_empty_before_closing():
    """Fast path: jaws placed beside the target (nothing between the fingers) end the trial as
    ``empty`` without closing; the full-fidelity trial does not succeed either."""
    T = _top_down(TOP - 0.02)
    T[1, 3] += 0.10                                      # 10 cm to the side of the box
    fast = simulate_grasps(LIGHT, LIB, "fetch", T[None], target_ids=[1])
    full = simulate_grasps(LIGHT, LIB, "fetch", T[None], target_ids=[1],
                           config=DynamicsConfig(fast=False))
    assert fast.reason[0] == "empty" and not full.success[0]
    assert fast.steps[0] < full.steps[0] / 4
    on = simulate_grasps(LIGHT, LIB, "fetch", _top_down(TOP - 0.02)[None], target_ids=[1])
    assert on.success[0], on.reason


def test_held_target_is_static_then_weightless_then_falls():
    """Single-object mode: a target that lost its supports stays at its pile pose while static,
    keeps it while weightless (float_target: free to be pushed, no weight), and falls once
    released."""
    from simmees.generation.dynamics.context import TrialContext
    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene.world import build_world

    client, _ = connect()
    try:
        world = build_world(client, STACK, LIB, bodies_for=[2])
        ctx = TrialContext(world, GripperBody(client, "fetch"), STACK, LIB, DynamicsConfig(),
                           hold_target=True)
        body = world.bodies[2]
        assert ctx.held == {body}
        z0 = ctx.begin(body)
        assert z0 == pytest.approx(1.5 * BOX[2], abs=1e-6)
        ctx.step(60)
        assert ctx.body_pose(body)[2, 3] == pytest.approx(z0, abs=1e-6)      # static
        ctx.float_target(body)
        assert body not in ctx.frozen and ctx.floating == body
        ctx.step(60)                                     # 0.25 s: free fall would be 31 cm
        assert ctx.body_pose(body)[2, 3] == pytest.approx(z0, abs=1e-3)      # weightless
        ctx.release(body)
        assert ctx.floating is None
        ctx.step(60)
        assert ctx.body_pose(body)[2, 3] < z0 - 0.05                         # falls
        ctx.end()
        ctx.close()
    finally:
        disconnect(client)


def test_lifted_target_freezes_what_is_below_with_the_full_verdict():
    """Fast path, ``freeze_lifted``: once the lifted box is above the tall box it stood on
    (with all the shake can lower it), that box is frozen for the rest of the trial; the
    verdict and the lift are those of the full-fidelity trial, and without the rule nothing
    is frozen."""
    for ee, pose in [("fetch", _top_down(2 * BOX[2] - 0.02)), ("suction_25mm",
                                                                _top_down(2 * BOX[2]))]:
        fast = simulate_grasps(STACK, LIB, ee, pose[None], target_ids=[2])
        off = simulate_grasps(STACK, LIB, ee, pose[None], target_ids=[2],
                              config=DynamicsConfig(freeze_lifted=False))
        full = simulate_grasps(STACK, LIB, ee, pose[None], target_ids=[2],
                               config=DynamicsConfig(fast=False))
        assert fast.frozen[0] == 1 and off.frozen[0] == 0, ee
        assert fast.success[0] and full.success[0], (ee, fast.reason, full.reason)
        assert fast.lift[0] == pytest.approx(full.lift[0], abs=0.01)


def test_path_skip_passes_bodies_beside_the_approach():
    """Fast path, ``path_skip``: jaws coming down around a box stop the clearance skip 1 cm
    from its top edges (beside the path); probing along the path skips further, and the grasp
    still succeeds like the full-fidelity one."""
    pose = _top_down(TOP - 0.02)[None]
    fast = simulate_grasps(LIGHT, LIB, "fetch", pose, target_ids=[1])
    off = simulate_grasps(LIGHT, LIB, "fetch", pose, target_ids=[1],
                          config=DynamicsConfig(path_skip=False))
    full = simulate_grasps(LIGHT, LIB, "fetch", pose, target_ids=[1],
                           config=DynamicsConfig(fast=False))
    assert fast.success[0] and off.success[0] and full.success[0]
    assert fast.steps[0] < off.steps[0]


def test_miss_recheck_ends_jaws_closing_away_from_the_target():
    """Fast path, ``miss_recheck``: the left finger starts 5 mm outside the box (so the first
    miss check cannot rule a touch out) and closes away from it; a later check ends the trial as
    ``empty`` before the jaws shut, and the full-fidelity trial does not succeed either."""
    from simmees.assets.end_effectors import get_end_effector

    left = get_end_effector("fetch").convex_parts()["left_finger"]
    outer = max(float(m.vertices[:, 1].max()) for m in left)    # grasp-frame y of its outside
    pose = _top_down(TOP - 0.02)
    pose[0, 3] = -BOX[0] / 2 - outer - 0.005                    # grasp y = world x
    fast = simulate_grasps(LIGHT, LIB, "fetch", pose[None], target_ids=[1])
    off = simulate_grasps(LIGHT, LIB, "fetch", pose[None], target_ids=[1],
                          config=DynamicsConfig(miss_recheck=False))
    full = simulate_grasps(LIGHT, LIB, "fetch", pose[None], target_ids=[1],
                           config=DynamicsConfig(fast=False))
    assert fast.reason[0] == "empty" and not full.success[0]
    assert fast.steps[0] < off.steps[0]


def test_fast_solver_settings_act_after_the_warm_up_on_the_fast_path_only():
    """``fast_approach_iterations`` / ``fast_closing_iterations`` / ``fast_residual_threshold``
    / ``fast_contact_processing``: the fast path's start state is the full-fidelity warm-up's
    (they act after it), the iteration counts hold in their phase only, full fidelity ignores
    them, and on the fast path they change the physics, not the verdict."""
    import pybullet as pb

    from simmees.generation.physics import disconnect

    plain = dict(fast_approach_iterations=0, fast_closing_iterations=0,
                 fast_residual_threshold=-1.0, fast_contact_processing=-1.0)
    cheap = dict(fast_approach_iterations=3, fast_closing_iterations=4,
                 fast_residual_threshold=1e-6, fast_contact_processing=0.0)
    starts, iters = [], []
    for over in (plain, cheap):
        client, ctx = _trial_context(PILE, cfg=DynamicsConfig(**over))

        def n_iter(c=client):
            return pb.getPhysicsEngineParameters(physicsClientId=c)["numSolverIterations"]

        try:
            starts.append([pb.getBasePositionAndOrientation(b, physicsClientId=client)
                           for b in ctx.world.bodies.values()])
            iters.append(n_iter())
            ctx.begin(ctx.world.bodies[1])
            iters.append(n_iter())
            ctx.solver_phase("closing")
            iters.append(n_iter())
            ctx.solver_phase("hold")
            iters.append(n_iter())
            ctx.solver_phase("closing")
            ctx.end()
            iters.append(n_iter())
        finally:
            ctx.close()
            disconnect(client)
    assert iters == [50] * 5 + [50, 3, 4, 50, 50]
    assert starts[0] == starts[1]          # the 20 kg plate settled with 50 iterations in both
    poses = np.stack([_top_down(TOP - 0.02), _tilted(_top_down(TOP - 0.02), 8.0)])
    runs = {(fast, name): simulate_grasps(LIGHT, LIB, "fetch", poses, target_ids=[1, 1],
                                          config=DynamicsConfig(fast=fast, **over))
            for fast in (False, True) for name, over in (("plain", plain), ("cheap", cheap))}
    for key in ("success", "reason", "lift", "slip", "steps"):
        np.testing.assert_array_equal(getattr(runs[False, "plain"], key),
                                      getattr(runs[False, "cheap"], key), err_msg=key)
    np.testing.assert_array_equal(runs[True, "cheap"].success, runs[False, "plain"].success)
    assert runs[False, "plain"].success.all()
    assert not np.array_equal(runs[True, "cheap"].lift, runs[True, "plain"].lift)


def test_jaws_shut_on_a_target_both_fingers_touch_are_not_empty():
    """Fast path, ``closed_gap``: jaws that close to within the gap of ``min_width`` end the
    trial as ``empty`` only when a finger is off the target. With the gap just above the
    opening at which the fingers clamp the 5 cm box (as when they pinch a thin part of an
    object, or press into one: bench scene 3's Fetch lifts, which full fidelity lifts), the
    trial goes on and lifts the box, as full fidelity does; a gap on nothing still ends
    it ``empty`` early."""
    pose = _top_down(TOP - 0.02)[None]
    free = simulate_grasps(LIGHT, LIB, "fetch", pose, target_ids=[1],
                           config=DynamicsConfig(closed_gap=-1.0))
    assert free.success[0], free.reason
    clamp = float(free.width[0])
    gap = clamp + 0.001 - get_end_effector("fetch").spec.min_width
    r = simulate_grasps(LIGHT, LIB, "fetch", pose, target_ids=[1],
                        config=DynamicsConfig(closed_gap=gap))
    assert r.success[0], r.reason
    beside = pose.copy()
    beside[0, 0, 3] += 0.12                      # jaws close on nothing, 12 cm to the side
    e = simulate_grasps(LIGHT, LIB, "fetch", beside, target_ids=[1],
                        config=DynamicsConfig(closed_gap=0.001, miss_check=False,
                                              miss_recheck=False))
    full = simulate_grasps(LIGHT, LIB, "fetch", beside, target_ids=[1],
                           config=DynamicsConfig(fast=False))
    assert e.reason[0] == "empty" and not full.success[0]
    assert e.steps[0] < full.steps[0] / 2


def test_fast_solver_settings_enter_the_config_hash_only_when_set():
    """The fast-path solver options are off by default and then leave ``config_hash`` as it
    was before they existed; set, they change the fast path's labels and so the hash."""
    from simmees.config import config_hash

    base = config_hash(Config())
    for name, value in (("fast_approach_iterations", 10), ("fast_closing_iterations", 20),
                        ("fast_residual_threshold", 1e-5), ("fast_contact_processing", 0.0)):
        cfg = Config()
        setattr(cfg.dynamics, name, value)
        assert config_hash(cfg) != base, name
