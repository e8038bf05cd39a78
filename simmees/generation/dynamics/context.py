"""The trial world: one rebuilt pile and gripper body, reset to the same start state before
every trial (docs/dynamics.md): warm-up, freezing by the planned motion, per-trial bookkeeping
and the outcome record the scripts of :mod:`.scripts` return."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from simmees.assets.library import ObjectLibrary
from simmees.config import DynamicsConfig
from simmees.generation.dynamics.freezing import FreezePlanner, Sweep
from simmees.generation.dynamics.gripper_body import GripperBody
from simmees.generation.physics import GRAVITY, pose_to_matrix
from simmees.generation.scene import Scene
from simmees.generation.scene.world import World

__all__ = ["TrialContext", "REST_SPEED"]

#: an object faster than this (m/s) at the end of the warm-up is not at rest (never frozen)
REST_SPEED = 0.01


#: activation flags every body gets before a trial: awake, never sleeping
AWAKE = pb.ACTIVATION_STATE_WAKE_UP | pb.ACTIVATION_STATE_DISABLE_SLEEPING


#: fast path: an object clear of the lifted target is frozen mid-trial only below this speed
#: (m/s, its fastest point)
CLEAR_SPEED = 0.02


class TrialContext:
    """One world + gripper, reset to the trial start state before every trial.

    The start state: the rebuilt pile after ``cfg.warmup_duration`` seconds of simulation with
    the gripper parked (so a pile that creeps after the rebuild has settled before any trial),
    saved with ``saveState``. Objects that moved more than ``cfg.unsettled_distance`` during the
    warm-up, or are faster than :data:`REST_SPEED` at its end, are ``unsettled`` and never frozen.

    ``hold_target`` (the single-object ablation, a world with one object): when the target moves
    in the warm-up (it rested on neighbours that are not in this world), it is put back at its
    pile pose and held there instead of falling away before the gripper arrives: static during
    the approach, weightless while the fingers close (:meth:`float_target`), under gravity again
    once they have closed or the cup attaches (:meth:`release`). A target that rests on the
    ground alone is left as the warm-up settled it.
    """

    def __init__(self, world: World, gripper: GripperBody, scene: Scene, library: ObjectLibrary,
                 cfg: DynamicsConfig, hold_target: bool = False) -> None:
        self.world, self.gripper, self.cfg = world, gripper, cfg
        self.c = world.client
        self.dt = cfg.time_step
        self.dynamics: dict[int, tuple[float, tuple[float, ...]]] = {}
        self.mesh_from_body: dict[int, np.ndarray] = {}
        self.meshes = {}
        #: body id -> its scene instance
        self.world_instances = {b: scene.instance(i) for i, b in world.bodies.items()}
        for instance_id, b in world.bodies.items():
            info = pb.getDynamicsInfo(b, -1, physicsClientId=self.c)
            self.dynamics[b] = (info[0], info[2])
            inst = scene.instance(instance_id)
            self.mesh_from_body[b] = np.linalg.inv(self.body_pose(b)) @ inst.pose
            self.meshes[b] = (library[inst.object_id].mesh, inst.scale)
        # No sleeping: a target left alone among frozen (static) neighbours would fall asleep and
        # a sleeping pair is never collided, so the cup or fingers would pass through it.
        for b in (*world.bodies.values(), gripper.body):
            pb.changeDynamics(b, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
                              physicsClientId=self.c)
        gripper.park()
        start = {b: pb.getBasePositionAndOrientation(b, physicsClientId=self.c)
                 for b in world.bodies.values()}
        self.unsettled = self._warm_up(cfg.warmup_duration)
        #: solver iterations per step now (:meth:`solver_phase`), and the trial's own count
        #: (:meth:`begin`: ``cfg.jaw_light_iterations`` on a light target between the jaws)
        self._iterations = self._trial_iterations = cfg.solver_iterations
        if cfg.fast:
            self._fast_engine()
        self.held: set[int] = set()
        self.floating: int | None = None
        if hold_target:
            for b in self.unsettled:
                pb.resetBasePositionAndOrientation(b, *start[b], physicsClientId=self.c)
                pb.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=self.c)
            self.held, self.unsettled = set(self.unsettled), set()
        self._probes: dict[int, tuple[int, np.ndarray]] = {}
        self.planner = FreezePlanner(world, gripper, cfg.freeze_margin, cfg.contact_depth,
                                     self.unsettled, cfg.closure_radius
                                     if cfg.closure_radius >= 0 else None,
                                     self._probe) if cfg.fast else None
        self.state = pb.saveState(physicsClientId=self.c)
        #: object body ids in the canonical (sorted) order
        self.order = sorted(world.bodies.values())
        self.frozen: list[int] = []
        # Bullet's collision-object array: ground, objects (creation order), gripper base and
        # links (others' ids as negative placeholders). One re-insert now puts an object last,
        # so every later switch swaps two objects and can be undone by switching.
        self._array = [-1, *world.bodies.values(), *range(-2, -3 - len(gripper.fingers), -1)]
        self._undo: list[int] = []
        self._reinsert(self.order[0])
        self._undo = []
        self.n_steps = 0
        #: ``lifted_lateral``: (xy min, xy max) the rest of the motion can sweep (set by the
        #: script before :meth:`freeze_below`)
        self.lateral: tuple[np.ndarray, np.ndarray] | None = None
        #: ``lazy_closure``: frozen body -> the bodies it rests on (woken when one moves)
        self.lazy: dict[int, list[int]] = {}
        self.constraints: list[int] = []
        self.filtered: list[int] = []

    def _warm_up(self, seconds: float) -> set[int]:
        """Simulate ``seconds`` with every object dynamic; the body ids not at rest after it."""
        bodies = list(self.world.bodies.values())
        p0 = {b: self.body_pose(b)[:3, 3] for b in bodies}
        n = int(round(seconds / self.dt)) if seconds > 0 else 0
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.c)
        out = set()
        for b in bodies:
            moved = float(np.linalg.norm(self.body_pose(b)[:3, 3] - p0[b]))
            speed = float(np.linalg.norm(pb.getBaseVelocity(b, physicsClientId=self.c)[0]))
            if moved > self.cfg.unsettled_distance or speed > REST_SPEED:
                out.add(b)
        return out

    def _fast_engine(self) -> None:
        """Fast path, after the warm-up (the start state is the full-fidelity one): the solver
        settings ``cfg.fast_residual_threshold`` and ``cfg.fast_contact_processing`` (each only
        where set; the per-phase iteration counts are set by :meth:`solver_phase`)."""
        cfg, c = self.cfg, self.c
        if cfg.fast_residual_threshold >= 0:
            pb.setPhysicsEngineParameter(solverResidualThreshold=cfg.fast_residual_threshold,
                                         physicsClientId=c)
        if cfg.fast_contact_processing >= 0:
            links = [(b, -1) for b in (self.world.ground, *self.world.bodies.values())]
            links += [(self.gripper.body, link) for link in (-1, *self.gripper.fingers)]
            for b, link in links:
                pb.changeDynamics(b, link, contactProcessingThreshold=cfg.fast_contact_processing,
                                  physicsClientId=c)

    def solver_phase(self, phase: str) -> None:
        """Set the constraint-solver iterations per step for the trial phase now starting.

        The trial's count (set by :meth:`begin`) is ``cfg.solver_iterations``, or
        ``cfg.jaw_light_iterations`` for parallel jaws on a target lighter than
        ``cfg.jaw_light_mass``. On the fast path ``"approach"`` and ``"closing"`` use
        ``cfg.fast_approach_iterations`` and ``cfg.fast_closing_iterations`` where set (not
        0); ``"hold"`` (also what :meth:`end` leaves) and unset phases use the trial's count."""
        cfg = self.cfg
        n = self._trial_iterations
        if self.planner is not None:
            n = {"approach": cfg.fast_approach_iterations,
                 "closing": cfg.fast_closing_iterations}.get(phase, 0) or n
        if n != self._iterations:
            pb.setPhysicsEngineParameter(numSolverIterations=int(n), physicsClientId=self.c)
            self._iterations = n

    def trial_iterations(self, target: int) -> int:
        """Solver iterations per step of a trial on body ``target``: ``cfg.solver_iterations``,
        or at least ``cfg.jaw_light_iterations`` for parallel jaws on a target (mass as
        simulated) lighter than ``cfg.jaw_light_mass``."""
        cfg = self.cfg
        light = bool(self.gripper.fingers) and self.dynamics[target][0] < cfg.jaw_light_mass
        return max(cfg.jaw_light_iterations, cfg.solver_iterations) if light \
            else cfg.solver_iterations

    def begin(self, target: int, sweeps: list[Sweep] | None = None,
              grasp: np.ndarray | None = None) -> float:
        """Reset to the trial start state and freeze what may be frozen (fast path, when the
        trial's planned motion ``sweeps`` and its ``grasp`` pose are given: every object that
        motion passes near stays dynamic, :meth:`FreezePlanner.swept`); returns the target
        body's z (m)."""
        # restoreState does not bring back the contact cache: a trial would warm-start from the
        # manifolds the previous one left. Scatter every body far apart for one step (which
        # empties every manifold), then restore: each trial starts from the same cold cache.
        for k, b in enumerate((*self.world.bodies.values(), self.gripper.body)):
            pb.resetBasePositionAndOrientation(b, [100.0 + 10 * k, 0, 50.0 + 10 * k],
                                               [0, 0, 0, 1], physicsClientId=self.c)
        pb.stepSimulation(physicsClientId=self.c)
        pb.restoreState(self.state, physicsClientId=self.c)
        self._canonical_order()
        self.n_steps = 0
        if self.planner is not None and sweeps is not None:
            lazy = self.cfg.lazy_closure >= 0
            # distance queries on unattached shape copies: nothing moves (lazy bodies are
            # queried too: one the motion passes near must not wait for its supports)
            skip = self.planner.lazy_split(target)[0] if lazy else \
                self.planner.dynamic_set(target)
            hits = self.planner.swept(target, grasp, sweeps, skip=skip)
            self.freeze(self.planner.frozen_set(target, hits))
            if lazy:
                self.lazy = self.planner.lazy_split(target, hits)[1]
                self.freeze(list(self.lazy))
        self.floating = None
        if target in self.held:
            self.freeze([target])
        self._trial_iterations = self.trial_iterations(target)
        self.solver_phase("approach")
        return self.body_pose(target)[2, 3]

    def jaw_friction(self, target: int) -> float:
        """Parallel jaws: set the gripper links' Coulomb mu for a trial on ``target`` so that a
        finger-target contact gets the mu of ``cfg.jaw_friction_combine``; returns that mu.

        Bullet multiplies the two bodies' mu. ``"product"``: the links keep
        ``cfg.finger_friction``, which the gripper is made with (``simulate_grasps`` builds it
        so; contact mu = finger_friction x target mu), so nothing is set per trial. ``"average"``
        (PhysX's default rule): the links get (finger_friction + mu_t) / 2 / mu_t, so the
        product with the target's mu_t is the average; a target with mu_t = 0 keeps 0 (no
        finger mu can change a product with 0). The links' contacts with other bodies get that
        finger mu times theirs (Bullet caps a combined mu at 10). No-op for a suction cup."""
        g, cfg = self.gripper, self.cfg
        if not g.fingers:
            return 0.0
        mu_t = float(pb.getDynamicsInfo(target, -1, physicsClientId=self.c)[1])
        mu_f = cfg.finger_friction
        if cfg.jaw_friction_combine != "average":
            # the links already have finger_friction (GripperBody, made with it): nothing to set
            return mu_f * mu_t
        want = 0.5 * (mu_f + mu_t)
        mu_f = want / mu_t if mu_t > 0.0 else mu_f
        want = want if mu_t > 0.0 else 0.0
        for link in (-1, *g.fingers):
            pb.changeDynamics(g.body, link, lateralFriction=mu_f, physicsClientId=self.c)
        return want

    def _probe(self, body: int) -> tuple[int, np.ndarray]:
        """(unattached copy of ``body``'s collision shape, T_body_shape), made once per body."""
        if body not in self._probes:
            from simmees.assets.decomposition import decomposition_path

            inst = self.world_instances[body]
            asset = self.world.library[inst.object_id]
            shape = pb.createCollisionShape(pb.GEOM_MESH, fileName=str(decomposition_path(asset)),
                                            meshScale=[inst.scale] * 3, physicsClientId=self.c)
            self._probes[body] = (shape, self.mesh_from_body[body])
        return self._probes[body]

    def float_target(self, target: int) -> None:
        """Make a target held by ``hold_target`` dynamic but weightless (gravity cancelled at
        every step; no-op otherwise): the closing fingers can push and turn it into their grip,
        as the neighbours it leaned on would let them."""
        if target in self.held and target in self.frozen:
            self._set_static(target, False)
            self.frozen.remove(target)
            self.floating = target

    def release(self, target: int) -> None:
        """Give a target held by ``hold_target`` its weight back (dynamic, if still static; no-op
        otherwise): the grasp has closed or the cup is about to attach."""
        self.float_target(target)
        if self.floating == target:
            self.floating = None

    def _set_static(self, b: int, static: bool) -> None:
        """``changeDynamics`` mass 0 (static) or the body's own mass and inertia (dynamic).

        Switching removes the body from Bullet's collision-object array (swap with the last
        element, pop) and appends it again; :attr:`_array` mirrors that array and
        :attr:`_undo` records, per switch, the element that was last (switching it back
        inverts the switch).
        """
        arr = self._array
        i, last = arr.index(b), arr[-1]
        arr[i], arr[-1] = last, b
        self._undo.append(last)
        if static:
            pb.changeDynamics(b, -1, mass=0.0, physicsClientId=self.c)
        else:
            mass, inertia = self.dynamics[b]
            pb.changeDynamics(b, -1, mass=mass, localInertiaDiagonal=inertia,
                              activationState=AWAKE, physicsClientId=self.c)

    def _reinsert(self, b: int) -> None:
        """Switch the dynamic body ``b`` static and back: it moves to the end of the array (as
        in :meth:`_set_static`) and gets a new, highest broadphase id."""
        self._set_static(b, True)
        self._set_static(b, False)
        self._undo.pop()          # the second switch acted on the last element: no move

    def _canonical_order(self) -> None:
        """Give every object a new broadphase proxy in body-id order.

        With ``deterministicOverlappingPairs`` the pairs are sorted by broadphase id, and the
        island sort the solver uses depends on the collision-object array order; freezing and
        unfreezing changes both. Re-inserting every body in a fixed order (from the array
        :meth:`end` restores) makes both the same at the start of every trial.
        """
        for b in self.order:
            self._reinsert(b)

    def freeze(self, bodies: list[int]) -> None:
        """Make ``bodies`` static (mass 0) for the rest of the trial (in the given order; undone
        by :meth:`end`)."""
        for b in bodies:
            if b not in self.frozen:
                self._set_static(b, True)
                self.frozen.append(b)

    def end(self) -> None:
        """Undo the trial's constraints, collision filters and frozen masses, and bring the
        collision-object array back to its order before :meth:`begin`."""
        for cid in self.constraints:
            pb.removeConstraint(cid, physicsClientId=self.c)
        for b in self.filtered:
            pb.setCollisionFilterPair(self.gripper.body, b, -1, -1, 1, physicsClientId=self.c)
        for b in self.frozen:
            self._set_static(b, False)
        undo, self._undo = self._undo, []
        for b in reversed(undo):
            self._reinsert(b)
        self._undo = []
        self.constraints, self.filtered, self.frozen = [], [], []
        self._trial_iterations = self.cfg.solver_iterations
        self.solver_phase("hold")
        self.floating = None
        self.lazy = {}
        self.lateral = None

    def clearance(self, limit: float) -> float:
        """Smallest distance (m, at most ``limit``) between the gripper and any object or the
        ground now."""
        d = float(limit)
        for b in (self.world.ground, *self.order):
            pts = pb.getClosestPoints(self.gripper.body, b, d, physicsClientId=self.c)
            if pts:
                d = min(d, min(float(p[8]) for p in pts))
        return max(d, 0.0)

    def freeze_clear(self, target: int, region: np.ndarray) -> None:
        """Fast path: freeze every dynamic object but the target that is at rest and farther
        than ``cfg.freeze_margin`` from the region the gripper and the carried target still
        occupy: the hull of their current AABBs and ``region`` ((2, 3), the top of the lift with
        the shake or move around it)."""
        c, m = self.c, self.cfg.freeze_margin
        boxes = [np.array(pb.getAABB(target, physicsClientId=c)), region]
        boxes += [np.array(pb.getAABB(self.gripper.body, link, physicsClientId=c))
                  for link in (-1, *self.gripper.fingers)]
        lo = np.min([b[0] for b in boxes], axis=0) - m
        hi = np.max([b[1] for b in boxes], axis=0) + m
        out = []
        for b in self.order:
            if b == target or b in self.frozen:
                continue
            blo, bhi = np.array(pb.getAABB(b, physicsClientId=c))
            if np.all(blo <= hi) and np.all(bhi >= lo):
                continue
            v, w = pb.getBaseVelocity(b, physicsClientId=c)
            if np.linalg.norm(v) + np.linalg.norm(w) * 0.5 * np.linalg.norm(bhi - blo) \
                    < CLEAR_SPEED:
                out.append(b)
        self.freeze(out)

    def freeze_below(self, target: int, floor: float) -> bool:
        """Fast path, after lift-off: freeze every dynamic object but the target whose AABB top
        is more than ``cfg.freeze_margin`` below ``floor`` (the lowest height the gripper and
        the carried target can reach for the rest of the trial). Nothing in a resting or
        settling pile rises on its own (a toppling or sliding body's top only sinks), so such an
        object can no longer touch the gripper or the target. Returns True when no dynamic
        object but the target is left (no need to check again)."""
        c, limit = self.c, floor - self.cfg.freeze_margin
        out, left = [], False
        for b in self.order:
            if b == target or b in self.frozen:
                continue
            lo, hi = pb.getAABB(b, physicsClientId=c)
            if hi[2] < limit:
                out.append(b)
                continue
            if self.lateral is not None:
                # beside the region the rest of the motion can sweep, and at rest
                m, (rlo, rhi) = self.cfg.freeze_margin, self.lateral
                if np.any(np.asarray(lo[:2]) > rhi + m) or np.any(np.asarray(hi[:2]) < rlo - m):
                    v, w = pb.getBaseVelocity(b, physicsClientId=c)
                    r = 0.5 * float(np.linalg.norm(np.subtract(hi, lo)))
                    if float(np.linalg.norm(v)) + float(np.linalg.norm(w)) * r < CLEAR_SPEED:
                        out.append(b)
                        continue
            left = True
        self.freeze(out)
        return not left

    def close(self) -> None:
        """Free the saved start state."""
        pb.removeState(self.state, physicsClientId=self.c)

    def step(self, n: int = 1) -> None:
        """Advance the simulation ``n`` steps (counted in :attr:`n_steps`)."""
        for _ in range(n):
            if self.floating is not None:      # external forces last one step
                b = self.floating
                pos = pb.getBasePositionAndOrientation(b, physicsClientId=self.c)[0]
                pb.applyExternalForce(b, -1, [0.0, 0.0, self.dynamics[b][0] * GRAVITY], pos,
                                      pb.WORLD_FRAME, physicsClientId=self.c)
            pb.stepSimulation(physicsClientId=self.c)
            if self.lazy:
                self._wake()
        self.n_steps += n

    def _wake(self) -> None:
        """``lazy_closure``: make dynamic every lazy (frozen) body one of whose dynamic
        supports has moved more than ``cfg.lazy_closure`` (m, translation + rotation angle ×
        half its AABB diagonal) from the start state: until then what rests on it has nothing
        to follow."""
        planner, c, limit = self.planner, self.c, self.cfg.lazy_closure
        moved: dict[int, bool] = {}
        for b in list(self.lazy):
            for s in self.lazy[b]:
                if s in self.frozen:
                    continue
                if s not in moved:
                    pos, quat = pb.getBasePositionAndOrientation(s, physicsClientId=c)
                    p0, q0 = planner.base[s]
                    dot = min(1.0, abs(float(np.dot(quat, q0))))
                    box = planner.aabb[s]
                    moved[s] = float(np.linalg.norm(np.subtract(pos, p0))) + 2 * np.arccos(dot) \
                        * 0.5 * float(np.linalg.norm(box[1] - box[0])) > limit
                if moved[s]:
                    self._set_static(b, False)
                    self.frozen.remove(b)
                    del self.lazy[b]
                    break

    def body_pose(self, body: int) -> np.ndarray:
        """T_world_body (4, 4) of ``body`` now (pybullet's base frame)."""
        pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=self.c)
        return pose_to_matrix(pos, quat)

    def mesh_pose(self, body: int) -> np.ndarray:
        """T_world_mesh now (the scene's object frame) of ``body``."""
        return self.body_pose(body) @ self.mesh_from_body[body]

    def surface_normal(self, body: int, point: np.ndarray) -> np.ndarray:
        """(3,) world outward normal of the true mesh of ``body`` nearest the world ``point``,
        in the mesh frame (constant under rigid motion)."""
        mesh, scale = self.meshes[body]
        T = self.mesh_pose(body)
        local = (np.linalg.inv(T) @ np.append(point, 1.0))[:3] / scale
        _, _, tri = mesh.nearest.on_surface(local[None])
        return mesh.face_normals[int(tri[0])].copy()

    def outcome(self, target: int, z0: float, reason: str, **kw) -> dict:
        """The trial's result fields (``reason`` becomes ``not_lifted`` below ``min_lift``);
        ends the trial."""
        lift = self.body_pose(target)[2, 3] - z0
        if reason == "success" and lift < self.cfg.min_lift:
            reason = "not_lifted"
        out = dict(success=reason == "success", reason=reason, lift=lift,
                   frozen=len(self.frozen), steps=self.n_steps)
        out.update(kw)
        self.end()
        return out
