"""Dynamics trials: grasp and suction candidates re-enacted in pybullet (paper §III-C.2, §III-D.2).

Every object of the settled pile is dynamic (``mode="clutter"``) or only the target is present
(``mode="single"``, the paper's SingleObjectDynamics ablation). Scripts (see docs/dynamics.md):

* parallel jaw: pre-grasp ``pregrasp_distance`` back along the approach → grasp pose → close
  (velocity control, per-finger ``closing_force`` limit) → lift ``lift_height`` → shake.
  Success: the target touches both fingers at the end and rose at least ``min_lift``.
* suction: approach along the cup axis until the cup touches the target; a fixed joint
  (cup ↔ target at the lip centre) replaces the contact; lift ``lift_height`` and move sideways.
  The joint breaks when its force exceeds the cup's ``force_limit`` or its bend exceeds
  ``bend_limit``. Success: still attached at the end and rose at least ``min_lift``.

Between candidates the world is reset with ``restoreState`` to a start state saved after a short
warm-up settle of the rebuilt pile; a trial depends only on the scene and the candidate. The fast
path (``DynamicsConfig.fast``) freezes objects that cannot take part (``changeDynamics`` mass 0,
restored afterwards; rule in :mod:`simmees.generation.dynamics.freezing`) and stops once the
outcome is irreversible; ``fast=False`` is the full-fidelity reference it is benchmarked against.
The scripts are in :mod:`simmees.generation.dynamics.scripts`.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from simmees.assets.end_effectors import EndEffector, get_end_effector
from simmees.assets.library import ObjectLibrary
from simmees.config import Config, DynamicsConfig
from simmees.generation.dynamics.context import TrialContext
from simmees.generation.dynamics.floor_drop import run_floor_drop, scale_masses
from simmees.generation.dynamics.gripper_body import GripperBody
from simmees.generation.dynamics.scripts import run_parallel_jaw, run_suction
from simmees.generation.physics import connect, disconnect
from simmees.generation.scene import Scene
from simmees.generation.scene.world import build_world

log = logging.getLogger(__name__)

__all__ = ["REASONS", "TrialResult", "TrialCache", "simulate_grasps", "infer_targets"]

#: break / failure reason codes stored in :attr:`TrialResult.reason`
REASONS: dict[str, str] = {
    "success": "the trial succeeded",
    "no_contact": "suction: the cup never touched the target on its approach",
    "tilt": "suction: cup axis more than bend_limit off the surface normal at contact",
    "force": "suction: the joint force exceeded the cup's force_limit (joint broke)",
    "bend": "suction: the joint bend exceeded bend_limit (joint broke)",
    "empty": "parallel jaw: after closing, the target is not between both fingers",
    "dropped": "parallel jaw: the target is not between both fingers at the end",
    "not_lifted": "held / attached at the end but rose less than min_lift",
}


@dataclass
class TrialResult:
    """Outcome of N trials (index i = candidate i).

    Attributes:
        success: (N,) bool label.
        reason: (N,) str, a key of :data:`REASONS`.
        lift: (N,) float64, rise of the target's centre of mass at the end (m).
        slip: (N,) float64, displacement of the target relative to the gripper frame between
            the grasp (after closing / attaching) and the end (m); NaN if never held.
        contacts: (N, 2) int32 contact points with the target at the end: (left, right finger)
            for parallel jaws, (cup, 0) for suction.
        width: (N,) float64 final jaw opening (m); 0 for suction.
        max_force: (N,) float64 largest suction-joint force (N); NaN for parallel jaws.
        max_bend: (N,) float64 largest suction-joint bend (rad); NaN for parallel jaws.
        target_ids: (N,) int64 target instance ids.
        frozen: (N,) int32 number of objects frozen during the trial (fast path).
        steps: (N,) int32 simulation steps taken.
    """

    success: np.ndarray
    reason: np.ndarray
    lift: np.ndarray
    slip: np.ndarray
    contacts: np.ndarray
    width: np.ndarray
    max_force: np.ndarray
    max_bend: np.ndarray
    target_ids: np.ndarray
    frozen: np.ndarray
    steps: np.ndarray
    mode: str = "clutter"
    end_effector: str = ""
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.success)

    @classmethod
    def empty(cls, n: int, mode: str, name: str) -> TrialResult:
        return cls(
            success=np.zeros(n, bool), reason=np.full(n, "", dtype="<U10"),
            lift=np.zeros(n), slip=np.full(n, np.nan), contacts=np.zeros((n, 2), np.int32),
            width=np.zeros(n), max_force=np.full(n, np.nan), max_bend=np.full(n, np.nan),
            target_ids=np.zeros(n, np.int64), frozen=np.zeros(n, np.int32),
            steps=np.zeros(n, np.int32), mode=mode, end_effector=name,
        )


class TrialCache:
    """Built trial worlds kept between :func:`simulate_grasps` calls on the same scene.

    Each entry is a private pybullet client holding one world + gripper + saved start state
    (:class:`~simmees.generation.dynamics.scripts.TrialContext`), keyed by (scene, end effector,
    bodies, settings). A later call with the same key runs its trials from that start state
    instead of rebuilding and re-warming the pile; since every trial is reset to the start state
    (cold contact cache, canonical collision-object order) a trial's result does not depend on
    which call ran it (docs/dynamics.md, "Determinism and resets"). Use one cache per scene and
    :meth:`close` it when done (the evaluator does this per worker).
    """

    def __init__(self) -> None:
        self._entries: dict[tuple, tuple[int, TrialContext]] = {}

    def get(self, key: tuple, build) -> TrialContext:
        if key not in self._entries:
            client, _ = connect()
            try:
                self._entries[key] = (client, build(client))
            except BaseException:
                disconnect(client)
                raise
        return self._entries[key][1]

    def discard(self, key: tuple) -> None:
        """Drop (and close) one entry, e.g. after a trial failed mid-way in it."""
        entry = self._entries.pop(key, None)
        if entry is not None:
            try:
                entry[1].close()
            finally:
                disconnect(entry[0])

    def __len__(self) -> int:
        return len(self._entries)

    def close(self) -> None:
        """Free every saved state and disconnect every client."""
        entries, self._entries = self._entries, {}
        for client, ctx in entries.values():
            try:
                ctx.close()
            finally:
                disconnect(client)


def infer_targets(scene: Scene, library: ObjectLibrary, points: np.ndarray) -> np.ndarray:
    """(N,) int64 instance id whose true surface is nearest each world point (N, 3)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    meshes = scene.instance_meshes(library)
    dist = np.stack([np.abs(m.nearest.signed_distance(points)) for m in meshes], axis=1)
    return np.array([scene.instances[j].instance_id for j in dist.argmin(axis=1)], np.int64)


def simulate_grasps(
    scene: Scene,
    library: ObjectLibrary,
    end_effector: EndEffector | str,
    poses: np.ndarray,
    widths: np.ndarray | Sequence[float] | None = None,
    mode: str | None = None,
    config: DynamicsConfig | Config | None = None,
    client: int | None = None,
    target_ids: np.ndarray | Sequence[int] | None = None,
    depths: np.ndarray | Sequence[float] | float | None = None,
    cache: TrialCache | None = None,
    on_trial: Callable[[], None] | None = None,
) -> TrialResult:
    """Run one dynamics trial per candidate.

    Args:
        scene, library: the settled scene and its object library.
        end_effector: an :class:`EndEffector` or a built-in name.
        poses: (N, 4, 4) float64 T_world_grasp. Parallel jaw: graspnetAPI frame (x approach,
            y closing, origin = grasp centre). Suction: x = −outward normal, origin = contact.
        widths: (N,) jaw opening before closing (m, clipped to the gripper's range; default
            max_width). Ignored for suction.
        mode: ``"clutter"`` or ``"single"`` (default ``config.mode``).
        config: trial settings: a :class:`DynamicsConfig` or a full :class:`Config` (its
            ``dynamics``); default :class:`DynamicsConfig`. ``config.fast`` picks the fast path.
        client: a pybullet client to use (reset); default a private one, closed afterwards.
        target_ids: (N,) target instance ids; default the instance nearest each pose origin.
        depths: parallel jaw: how far the fingertips reach past the origin along x (m), scalar
            or (N,); default half the pad length (pads centred on the origin).
        cache: keep the built world(s) in this :class:`TrialCache` (its own clients; ``client``
            is then unused) and reuse them on later calls with the same scene, end effector
            and settings. Results are identical to building afresh.
        on_trial: called after each trial (progress bars).

    Returns:
        :class:`TrialResult`.
    """
    if isinstance(config, Config):
        config = config.dynamics
    cfg = config or DynamicsConfig()
    mode = mode or cfg.mode
    if mode not in ("clutter", "single"):
        raise ValueError(f"mode must be 'clutter' or 'single', got {mode!r}")
    ee = get_end_effector(end_effector) if isinstance(end_effector, str) else end_effector
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    n = len(poses)
    result = TrialResult.empty(n, mode, ee.name)
    if n == 0:
        return result
    if target_ids is None:
        targets = infer_targets(scene, library, poses[:, :3, 3])
    else:
        targets = np.asarray(target_ids, dtype=np.int64).reshape(n)
    known = {i.instance_id for i in scene.instances}
    if not set(targets.tolist()) <= known:
        raise ValueError(f"target ids {sorted(set(targets.tolist()) - known)} not in the scene")
    result.target_ids[:] = targets
    spec = ee.spec
    if ee.is_suction:
        open_w = np.zeros(n)
        depth = np.zeros(n)
    else:
        open_w = np.full(n, spec.max_width) if widths is None else np.asarray(widths, float)
        open_w = np.clip(open_w.reshape(n), spec.min_width, spec.max_width)
        d = spec.pad_length / 2 if depths is None else depths
        depth = np.broadcast_to(np.asarray(d, dtype=np.float64), (n,)).copy()

    # the parallel-jaw trials' own solver iterations (DynamicsConfig.jaw_solver_iterations)
    run_cfg = cfg
    if not ee.is_suction and cfg.jaw_solver_iterations > 0:
        run_cfg = dataclasses.replace(cfg, solver_iterations=cfg.jaw_solver_iterations)

    def build(c: int, bodies: list[int] | None) -> TrialContext:
        world = build_world(c, scene, library, bodies_for=bodies)
        if not ee.is_suction:      # the authors' grasp density (floor_drop.scale_masses)
            scale_masses(c, list(world.bodies.values()), cfg.jaw_mass_scale)
        pb.setPhysicsEngineParameter(fixedTimeStep=cfg.time_step,
                                     numSolverIterations=run_cfg.solver_iterations,
                                     deterministicOverlappingPairs=1, physicsClientId=c)
        gripper = GripperBody(c, ee, arm_force=cfg.arm_force, friction=cfg.finger_friction)
        return TrialContext(world, gripper, scene, library, run_cfg,
                            hold_target=mode == "single")

    own = client is None and cache is None
    if own:
        client, _ = connect()
    try:
        groups = [np.arange(n)] if mode == "clutter" else \
            [np.flatnonzero(targets == t) for t in np.unique(targets)]
        for idx in groups:
            bodies = None if mode == "clutter" else [int(targets[idx[0]])]
            key = None
            if cache is not None:
                key = (scene.scene_id, scene.seed, id(scene), id(library), ee.name, repr(ee.spec),
                       None if bodies is None else tuple(bodies), repr(run_cfg))
                ctx = cache.get(key, lambda c, b=bodies: build(c, b))
            else:
                ctx = build(client, bodies)
            try:
                for i in idx:
                    T = poses[i]
                    if not ee.is_suction:
                        T = T.copy()
                        T[:3, 3] += T[:3, 0] * depth[i]   # canonical body frame: tips at x = 0
                    run = run_suction if ee.is_suction else \
                        run_floor_drop if cfg.jaw_trial == "floor_drop" else run_parallel_jaw
                    out = run(ctx, T, int(targets[i]), float(open_w[i]))
                    for name, value in out.items():
                        getattr(result, name)[i] = value
                    if on_trial is not None:
                        on_trial()
            except BaseException:
                if cache is not None:      # a trial stopped mid-way: its world is not reset
                    cache.discard(key)
                raise
            if cache is None:
                ctx.close()
    finally:
        if own:
            disconnect(client)
    result.extra["config"] = cfg
    log.debug("%s %s: %d/%d trials succeeded", ee.name, mode, int(result.success.sum()), n)
    return result
