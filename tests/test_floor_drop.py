"""The authors' floor-drop parallel-jaw trial on a tiny pile; the paper-faithful study config and
the per-bin failure breakdown on toy input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb
import pytest
import trimesh

from simmees.assets.end_effectors import get_end_effector
from simmees.assets.library import ObjectLibrary
from simmees.config import Config, DynamicsConfig, config_hash
from simmees.generation.dynamics.floor_drop import ground_height, run_floor_drop
from simmees.generation.dynamics.trials import REASONS, simulate_grasps
from simmees.generation.scene import Scene, SceneInstance
from simmees.studies.ablation import (
    ablation_config,
    authors_standoffs,
    failure_breakdown,
    faithful_config,
)

BOX = (0.05, 0.05, 0.10)
LIB = ObjectLibrary.from_meshes([trimesh.creation.box(BOX)], names=["box"])
DROP = DynamicsConfig(jaw_trial="floor_drop")


def _inst(i: int, mass: float, mu: float, x: float) -> SceneInstance:
    T = np.eye(4)
    T[:3, 3] = [x, 0.0, BOX[2] / 2]
    return SceneInstance(i, 0, f"o{i}", "custom", 1, 1, 1.0, mass, mu, T)


# two boxes 12 cm apart: the Fetch (7.8 cm opening) grasps one without touching the other
PILE = Scene(0, 0, [_inst(1, 0.3, 0.6, 0.0), _inst(2, 0.3, 0.6, 0.12)], LIB.fingerprint)


def _top_down(x: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 0], T[:3, 1] = [0, 0, -1], [1, 0, 0]
    T[:3, 2] = np.cross(T[:3, 0], T[:3, 1])
    T[:3, 3] = [x, 0.0, z]
    return T


GRASP = _top_down(0.0, BOX[2] - 0.02)


@pytest.mark.parametrize("fast", [True, False])
def test_held_box_stays_unheld_neighbour_falls(fast):
    """The held box hangs in the jaws (fell < 1 cm) while the floor drops 20 cm; its neighbour
    falls with the floor; the ground is back at 0 afterwards."""
    from simmees.generation.dynamics.context import TrialContext
    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene.world import build_world

    cfg = dataclasses.replace(DROP, fast=fast)
    client, _ = connect()
    try:
        world = build_world(client, PILE, LIB)
        ctx = TrialContext(world, GripperBody(client, "fetch"), PILE, LIB, cfg)
        T = GRASP.copy()
        T[:3, 3] += T[:3, 0] * ctx.gripper.spec.pad_length / 2   # body frame: tips at x = 0
        z_other = ctx.body_pose(world.bodies[2])[2, 3]
        out = run_floor_drop(ctx, T, 1, ctx.gripper.spec.max_width)
        assert out["success"], out["reason"]
        assert -out["lift"] < 0.01
        assert out["frozen"] == 0           # nothing is frozen when the floor moves
        fell = z_other - ctx.body_pose(world.bodies[2])[2, 3]
        assert fell > 0.15, fell
        assert ground_height(ctx) == 0.0
        ctx.close()
    finally:
        disconnect(client)


@pytest.mark.parametrize("fast", [True, False])
def test_floor_drop_verdicts(fast):
    """Held → success; jaws closing beside the box → it falls with the floor (not success);
    a frictionless box slips out (dropped or empty)."""
    cfg = dataclasses.replace(DROP, fast=fast)
    slick = Scene(0, 0, [_inst(1, 2.0, 0.0, 0.0)], LIB.fingerprint)
    poses = np.stack([GRASP, _top_down(0.06, BOX[2] - 0.02)])
    r = simulate_grasps(PILE, LIB, "fetch", poses, target_ids=[1, 1], config=cfg)
    assert r.success[0], r.reason[0]
    assert not r.success[1] and r.lift[1] < -0.10 or (fast and r.reason[1] == "empty")
    s = simulate_grasps(slick, LIB, "fetch", GRASP[None], target_ids=[1], config=cfg)
    assert not s.success[0] and s.reason[0] in ("dropped", "empty")
    assert set(r.reason.tolist()) | set(s.reason.tolist()) <= set(REASONS)


def test_lift_trial_is_still_the_default():
    """Without ``jaw_trial = "floor_drop"`` the gripper lifts (the box rises ≥ 10 cm)."""
    r = simulate_grasps(PILE, LIB, "fetch", GRASP[None], target_ids=[1])
    assert r.success[0] and r.lift[0] > 0.10


def test_jaw_mass_scale_only_for_parallel_jaws(monkeypatch):
    """The trial world's masses are scaled for the jaws, not for the cup."""
    seen: dict[str, list[float]] = {}
    import simmees.generation.dynamics.trials as trials

    real = trials.TrialContext

    def spy(world, gripper, *a, **k):
        seen[gripper.ee.name] = [pb.getDynamicsInfo(b, -1, physicsClientId=world.client)[0]
                                 for b in world.bodies.values()]
        return real(world, gripper, *a, **k)

    monkeypatch.setattr(trials, "TrialContext", spy)
    cfg = dataclasses.replace(DROP, jaw_mass_scale=0.5)
    simulate_grasps(PILE, LIB, "fetch", GRASP[None], target_ids=[1], config=cfg)
    top = _top_down(0.0, BOX[2])
    simulate_grasps(PILE, LIB, "suction_15mm", top[None], target_ids=[1], config=cfg)
    assert seen["fetch"] == pytest.approx([0.15, 0.15])
    assert seen["suction_15mm"] == pytest.approx([0.3, 0.3])


def test_faithful_config_and_default_hash():
    """The faithful study config follows the authors' code; the default config's hash does not
    depend on the floor-drop fields at their defaults."""
    cfg = faithful_config(ablation_config())
    assert cfg.scene.mass_model == "authors" and cfg.scene.authors_density == 100.0
    d = cfg.dynamics
    # the jaws' 600 kg/m³ departs from the authors' 50 (Bullet does not hold such light
    # objects; docs/reproduction.md); jaw_density=50 is their value
    assert d.jaw_trial == "floor_drop" and d.jaw_mass_scale == 6.0 and not d.shake
    assert faithful_config(ablation_config(), jaw_density=50.0).dynamics.jaw_mass_scale == 0.5
    assert (d.lift_height, d.min_lift, d.move_distance) == (0.30, 0.10, 0.0)
    assert cfg.scene.friction_range == (0.0, 1.0)        # the paper's own statement is kept
    # their analytic check's middle box, where ours counts samples between the pads
    assert cfg.collision.closing_check == "mid_cube"
    assert ablation_config().collision.closing_check == "pads"
    # the paper's standoffs stay ("from 0 to d"); authors_standoffs gives their code's 1-7 cm
    assert cfg.candidates.grasp_standoff_range == (0.0, 1.0)
    fd = get_end_effector("fetch").spec.finger_depth
    lo, hi = authors_standoffs(cfg).candidates.grasp_standoff_range
    assert (lo * fd, hi * fd) == pytest.approx((0.01, 0.07))
    assert cfg.candidates.grasp_standoff_range == (0.0, 1.0)  # a copy: cfg is unchanged
    # their cup approach check: rays from the lip ring (ours sweeps the cup and its shaft)
    assert cfg.seal.approach_check == "ring_rays"
    assert ablation_config().seal.approach_check == "swept"
    base = ablation_config()
    # PhysX's contacts where their code sets nothing; enough solver iterations for light targets
    assert (d.jaw_friction_combine, d.finger_friction, d.jaw_solver_iterations) == \
        ("average", 0.5, 300)
    assert (base.dynamics.jaw_friction_combine, base.dynamics.finger_friction,
            base.dynamics.jaw_solver_iterations) == ("product", 1.0, 0)
    base = ablation_config()
    assert base.dynamics.jaw_trial == "lift" and base.scene.mass_model == "calibrated"
    assert config_hash(cfg) != config_hash(base)
    # the hash of the default config without the light-target iterations is the one it had
    # before the floor-drop fields existed
    changed = Config()
    changed.dynamics.jaw_mass_scale = 0.7
    assert config_hash(changed) != config_hash(Config())
    import hashlib
    import json

    from simmees.config import HASH_NEUTRAL, config_to_dict

    data = config_to_dict(Config())
    data.pop("end_effector_specs")
    for k in HASH_NEUTRAL:  # how a dataset is computed, never in the hash
        data.pop(k)
    for k in ("jaw_trial", "floor_drop_distance", "floor_drop_duration", "floor_fall_limit",
              "jaw_mass_scale", "fast_approach_iterations", "fast_closing_iterations",
              "fast_residual_threshold", "fast_contact_processing", "jaw_solver_iterations",
              "jaw_friction_combine", "finger_friction", "jaw_light_mass", "jaw_light_iterations"):
        data["dynamics"].pop(k)
    for k in ("grasp_rotation_symmetry", "grasp_standoff_range"):
        data["candidates"].pop(k)
    for k in ("closing_check", "mid_cube_size"):
        data["collision"].pop(k)
    data["seal"].pop("approach_check")
    old = hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode())
    # the light-target iterations and the half-turn rotations (both on by default) change the
    # jaw labels and so the hash; off, the hash is the one from before all of these fields
    before = Config()
    before.dynamics.jaw_light_iterations = 0
    before.candidates.grasp_rotation_symmetry = 1
    assert config_hash(before) == old.hexdigest()[:16]
    assert config_hash(Config()) != old.hexdigest()[:16]


def test_failure_breakdown_on_toy_trials():
    mass = np.array([0.01, 0.1, 0.1, 0.3, 1.0, 1.0])
    mu = np.array([0.1, 0.1, 0.5, 0.5, 0.9, 0.9])
    reason = np.array(["dropped", "success", "success", "empty", "dropped", "success"])
    b = failure_breakdown(mass, mu, reason, mass_edges=(0.05, 0.2, 0.5), mu_edges=(0.2, 0.7))
    assert list(b["mass"]) == ["<0.05 kg", "0.05-0.2 kg", "0.2-0.5 kg", ">=0.5 kg"]
    assert b["mass"]["<0.05 kg"] == {"trials": 1, "success": 0.0, "dropped": 1}
    assert b["mass"]["0.05-0.2 kg"] == {"trials": 2, "success": 1.0}
    assert b["mass"][">=0.5 kg"] == {"trials": 2, "success": 0.5, "dropped": 1}
    assert b["mu"]["<0.2"] == {"trials": 2, "success": 0.5, "dropped": 1}
    assert b["mu"]["0.2-0.7"] == {"trials": 2, "success": 0.5, "empty": 1}
    assert b["mu"][">=0.7"]["trials"] == 2
    assert sum(r["trials"] for r in b["mu"].values()) == len(mass)
    with pytest.raises(ValueError):
        failure_breakdown(mass, mu[:3], reason)


# a thin light plate standing on the ground, 2 mm thick along y (the Fetch's closing axis)
PLATE = (0.06, 0.002, 0.08)
PLATE_LIB = ObjectLibrary.from_meshes([trimesh.creation.box(PLATE)], names=["plate"])


def _plate(mass: float) -> Scene:
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, PLATE[2] / 2]
    return Scene(0, 0, [SceneInstance(1, 0, "plate", "custom", 1, 1, 1.0, mass, 0.5, T)],
                 PLATE_LIB.fingerprint)


def test_light_thin_plate_needs_the_jaw_solver_iterations():
    """Bullet's solver at 50 iterations lets the 60 N fingers close through a 20 g, 2 mm plate
    (the final opening is below the plate's thickness: the pads passed through it);
    ``jaw_solver_iterations = 300`` stops them on its faces (opening = plate + the two 2 mm
    pads, within 1 mm). Measured in docs/reproduction.md ("Why the faithful jaw trials
    fail")."""
    grasp = np.eye(4)
    grasp[:3, 0], grasp[:3, 1] = [0, 0, -1], [0, 1, 0]
    grasp[:3, 2] = np.cross(grasp[:3, 0], grasp[:3, 1])
    grasp[:3, 3] = [0.0, 0.0, PLATE[2] - 0.03]
    pads = 2 * get_end_effector("fetch").spec.pad_thickness
    widths = {}
    for it in (0, 300):
        # jaw_light_iterations off: the plate is light, so the default would raise it to 300
        cfg = dataclasses.replace(DROP, fast=False, jaw_solver_iterations=it,
                                  jaw_light_iterations=0)
        r = simulate_grasps(_plate(0.02), PLATE_LIB, "fetch", grasp[None], depths=[0.025],
                            target_ids=[1], config=cfg, mode="single")
        widths[it] = float(r.width[0])
    assert widths[0] < PLATE[1], widths            # closed through (Bullet at 50 iterations)
    assert abs(widths[300] - (PLATE[1] + pads)) < 0.001, widths


@pytest.mark.parametrize("ee", ["fetch", "robotiq_2f140"])
@pytest.mark.parametrize("fast", [False, True])
def test_light_targets_get_the_jaw_light_iterations(ee, fast):
    """The default lift trial on a 20 g, 2 mm plate: with ``jaw_light_iterations`` off the
    fingers end closer than the plate is thick (closed through it: Bullet's 50 iterations);
    by default (a target under ``jaw_light_mass`` gets 300) they stop on its faces and lift
    it. A 1 kg plate keeps 50 iterations (measured: it needs no more), as does every suction
    trial."""
    from simmees.generation.dynamics.context import TrialContext
    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene.world import build_world

    grasp = np.eye(4)
    grasp[:3, 0], grasp[:3, 1] = [0, 0, -1], [0, 1, 0]
    grasp[:3, 2] = np.cross(grasp[:3, 0], grasp[:3, 1])
    grasp[:3, 3] = [0.0, 0.0, PLATE[2] - 0.03]
    widths = {}
    for name, over in (("off", {"jaw_light_iterations": 0}), ("default", {})):
        cfg = DynamicsConfig(fast=fast, **over)
        r = simulate_grasps(_plate(0.02), PLATE_LIB, ee, grasp[None], depths=[0.025],
                            target_ids=[1], config=cfg)
        widths[name] = (float(r.width[0]), str(r.reason[0]))
    assert widths["off"][0] < PLATE[1], widths
    assert widths["default"][0] > PLATE[1] + 0.001 and widths["default"][1] == "success", widths
    for mass, gripper, want in ((0.02, ee, 300), (1.0, ee, 50), (0.02, "suction_15mm", 50)):
        client, _ = connect()
        try:
            scene = _plate(mass)
            world = build_world(client, scene, PLATE_LIB)
            pb.setPhysicsEngineParameter(numSolverIterations=50, physicsClientId=client)
            ctx = TrialContext(world, GripperBody(client, gripper), scene, PLATE_LIB,
                               DynamicsConfig(fast=fast))
            ctx.begin(world.bodies[1])
            n = pb.getPhysicsEngineParameters(physicsClientId=client)["numSolverIterations"]
            ctx.end()
            after = pb.getPhysicsEngineParameters(physicsClientId=client)["numSolverIterations"]
            ctx.close()
        finally:
            disconnect(client)
        assert (n, after) == (want, 50), (mass, gripper)


@pytest.mark.parametrize("combine, mu_t, want", [("product", 0.2, 0.2), ("average", 0.2, 0.35),
                                                  ("average", 0.9, 0.7), ("average", 0.0, 0.0)])
def test_jaw_friction_combine(combine, mu_t, want):
    """The finger-target contact mu (Bullet multiplies the two bodies' mu): "product" keeps
    finger_friction x mu_t (1 x mu_t by default); "average" with finger_friction 0.5 gives
    PhysX's (0.5 + mu_t) / 2; a frictionless target stays frictionless."""
    from simmees.generation.dynamics.context import TrialContext
    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene.world import build_world

    f = 1.0 if combine == "product" else 0.5
    cfg = dataclasses.replace(DROP, jaw_friction_combine=combine, finger_friction=f)
    scene = Scene(0, 0, [_inst(1, 0.3, mu_t, 0.0)], LIB.fingerprint)
    client, _ = connect()
    try:
        world = build_world(client, scene, LIB)
        g = GripperBody(client, "fetch", friction=f)
        ctx = TrialContext(world, g, scene, LIB, cfg)
        body = world.bodies[1]
        assert ctx.jaw_friction(body) == pytest.approx(want)
        for link in (-1, *g.fingers):
            mu_f = pb.getDynamicsInfo(g.body, link, physicsClientId=client)[1]
            assert mu_f * mu_t == pytest.approx(want)
        ctx.close()
    finally:
        disconnect(client)
