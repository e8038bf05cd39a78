"""The parallel-jaw and suction trial scripts (paper §III-C.2, §III-D.2; see docs/dynamics.md).

A script takes a :class:`TrialContext`, the gripper body pose ``T`` (4, 4, world frame; for
parallel jaws the fingertips at x = 0, for suction the lip centre) and the target instance id,
and returns a dict of :class:`~simmees.generation.dynamics.trials.TrialResult` fields for that
trial.
Settings (SI units) come from :class:`~simmees.config.DynamicsConfig`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pybullet as pb

from simmees.config import DynamicsConfig
from simmees.generation.dynamics.context import REST_SPEED, TrialContext
from simmees.generation.dynamics.freezing import Sweep, transform_points
from simmees.generation.dynamics.gripper_body import FINGER_SPEED, GripperBody
from simmees.generation.physics import matrix_to_pose, quaternions

__all__ = ["run_parallel_jaw", "run_suction"]

#: fast path: the approach skip repeats at most this often, and stops below a move of SKIP_MIN (m)
SKIP_ITERATIONS = 8
SKIP_MIN = 0.001
#: fast path (``path_skip``): the approach path is probed every PATH_STEP (m); the skipped part
#: keeps more than PATH_GAP (m) from every body
PATH_STEP = 0.005
PATH_GAP = 0.002


def _steps(seconds: float, dt: float) -> int:
    return max(1, int(round(seconds / dt)))


def _min_jerk(n: int) -> np.ndarray:
    """(n,) minimum-jerk progress s(k/n), k = 1..n, from 0 to 1."""
    t = np.arange(1, n + 1) / n
    return 10 * t**3 - 15 * t**4 + 6 * t**5


def _skip_free_approach(ctx: TrialContext, pre: np.ndarray, x: np.ndarray, length: float,
                        width: float | None) -> float:
    """Fast path: move the parked-at-``pre`` gripper along ``x`` through the free space in
    front of it, stopping ``cfg.approach_clearance`` short of the nearest body (a translation
    by s changes no distance by more than s, so nothing is touched on the skipped part).
    Repeated from each new pose (conservative advancement: a body beside the path limits one
    move, not the next) up to :data:`SKIP_ITERATIONS` times or until a move is shorter than
    :data:`SKIP_MIN`. Updates ``pre`` in place; returns the distance (m) skipped, at most
    ``length``."""
    gap, done = ctx.cfg.approach_clearance, 0.0
    quat = matrix_to_pose(pre)[1]
    for _ in range(SKIP_ITERATIONS):
        free = min(length - done, ctx.clearance(length - done + gap) - gap)
        if free < SKIP_MIN:
            break
        done += free
        ctx.gripper.teleport(pre[:3, 3] + x * done, quat, width)
    if ctx.cfg.path_skip and length - done > gap:
        # a body beside the path stops the clearance skip; along the path itself there may
        # still be free way
        more = _free_path(ctx, pre, x, done, length, width)
        if more > 0.0:
            done += more
            ctx.gripper.teleport(pre[:3, 3] + x * done, quat, width)
    if done <= 0.0:
        return 0.0
    pre[:3, 3] += x * done
    ctx.gripper.place(pre, width)
    return done


def _free_path(ctx: TrialContext, pre: np.ndarray, x: np.ndarray, start: float, length: float,
               width: float | None) -> float:
    """Fast path: how far (m) beyond ``start`` the gripper at ``pre`` may be moved along ``x``
    (at most to ``length``) so that on the skipped part it stays more than
    :data:`PATH_GAP` from every body and the rest of the way runs at least
    ``cfg.approach_clearance`` before it comes that near anything.

    The path is sampled every :data:`PATH_STEP` with unattached copies of the gripper's link
    shapes (:meth:`GripperBody.probe_frames`, nothing moves), each query within PATH_GAP + half
    a step (distances change by at most the translation, so clear samples certify the
    segments between them); bodies whose AABB is far from the sample are not queried."""
    c, g, planner = ctx.c, ctx.gripper, ctx.planner
    frames = g.probe_frames(width)
    d = PATH_GAP + PATH_STEP / 2
    hull = planner.hull_points
    bodies = [ctx.world.ground, *ctx.order]
    boxes = np.array([pb.getAABB(b, physicsClientId=c) for b in bodies])
    hit = length
    for s in np.arange(start + PATH_STEP, length + PATH_STEP / 2, PATH_STEP):
        P = pre.copy()
        P[:3, 3] += x * min(s, length)
        pts = transform_points(P, hull)
        lo, hi = pts.min(axis=0) - d, pts.max(axis=0) + d
        near = np.flatnonzero(np.all(boxes[:, 0] <= hi, axis=1) & np.all(boxes[:, 1] >= lo, axis=1))
        touched = False
        for sh, off in frames:
            Q = P @ off
            q = matrix_to_pose(Q)[1]
            for i in near:
                if pb.getClosestPoints(bodies[i], -1, d, collisionShapeB=sh,
                                       collisionShapePositionB=Q[:3, 3].tolist(),
                                       collisionShapeOrientationB=list(q), physicsClientId=c):
                    touched = True
                    break
            if touched:
                break
        if touched:
            hit = s - PATH_STEP / 2
            break
    return max(0.0, min(hit, length) - ctx.cfg.approach_clearance - start)


def _jaws_miss(ctx: TrialContext, T: np.ndarray, target: int) -> bool:
    """Fast path, parallel jaws at the end of the approach: True when closing cannot touch the
    target, so the trial is ``empty``. The target is at rest (slower than :data:`REST_SPEED`)
    and stays farther than ``cfg.freeze_margin`` + the wrist's remaining way to the grasp pose
    ``T`` (translation + rotation × gripper reach) from both fingers all along their travel to
    the closed limit (:meth:`GripperBody.closing_sweep_near`)."""
    g, c = ctx.gripper, ctx.c
    v, w = pb.getBaseVelocity(target, physicsClientId=c)
    lo, hi = pb.getAABB(target, physicsClientId=c)
    r = 0.5 * float(np.linalg.norm(np.subtract(hi, lo)))
    if float(np.linalg.norm(v)) + float(np.linalg.norm(w)) * r >= REST_SPEED:
        return False
    P = g.pose()
    # rotation angle between the gripper now and T: no point within reach moves farther than
    # angle x reach
    turn = math.acos(max(-1.0, min(1.0, (float(np.trace(P[:3, :3].T @ T[:3, :3])) - 1) / 2)))
    lag = float(np.linalg.norm(T[:3, 3] - P[:3, 3])) + turn * ctx.planner.reach
    return not g.closing_sweep_near(target, ctx.cfg.freeze_margin + lag)


def _floor(ctx: TrialContext, target: int, pos: np.ndarray, R: np.ndarray) -> float:
    """Fast path: the lowest height (m) the gripper and the carried ``target`` can reach while
    the wrist follows the rest of its planned path (positions (n, 3), rotations (n, 3, 3)).

    Now their lowest point is the smallest AABB bottom of the target and the gripper links;
    moving to a planned pose lowers a point within reach r of the wrist by at most the drop of
    the wrist plus θ·r (θ the rotation angle from the gripper's present orientation), so the
    floor is that bottom minus the largest such drop (none when the path only rises)."""
    c, g = ctx.c, ctx.gripper
    boxes = [pb.getAABB(target, physicsClientId=c)]
    boxes += [pb.getAABB(g.body, link, physicsClientId=c) for link in (-1, *g.fingers)]
    bottom = min(b[0][2] for b in boxes)
    if not len(pos):
        return bottom
    P = g.pose()
    lo, hi = np.asarray(boxes[0][0]), np.asarray(boxes[0][1])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    reach = max(ctx.planner.reach, float(np.linalg.norm(corners - P[:3, 3], axis=1).max()))
    tr = np.einsum("ij,nij->n", P[:3, :3], R)
    theta = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    drop = float(np.max(P[2, 3] - pos[:, 2] + theta * reach))
    if ctx.cfg.lifted_lateral:
        # the same bound sideways: the region the gripper and target can still sweep
        side = float(np.max(np.linalg.norm(pos[:, :2] - P[:2, 3], axis=1) + theta * reach))
        ctx.lateral = (np.min([b[0][:2] for b in boxes], axis=0) - side,
                       np.max([b[1][:2] for b in boxes], axis=0) + side)
    return bottom - max(drop, 0.0)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between the vectors a, b (3,)."""
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.acos(max(-1.0, min(1.0, c)))


def _shake_offsets(n: int, dt: float, cfg: DynamicsConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """(world translation (3,), grasp-frame rotation (3, 3)) per shake step, enveloped by
    sin^2 so the motion starts and ends at rest."""
    from scipy.spatial.transform import Rotation

    dps, rvs = [], []
    for k in range(1, n + 1):
        env = math.sin(math.pi * k / n) ** 2
        w = 2 * math.pi * cfg.shake_frequency * k * dt
        dps.append(cfg.shake_translation * env
                   * np.array([math.sin(w), math.cos(w) - 1, math.sin(2 * w)]))
        rvs.append(cfg.shake_rotation * env * np.array([0.0, math.sin(w), math.sin(2 * w)]))
    mats = Rotation.from_rotvec(np.array(rvs).reshape(-1, 3)).as_matrix()
    return list(zip(dps, mats, strict=True))


def _poses(positions: np.ndarray, R: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    """(n, 4, 4) poses from positions (n, 3) and one rotation (3, 3) or n of them."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    out = np.tile(np.eye(4), (len(positions), 1, 1))
    out[:, :3, :3] = R
    out[:, :3, 3] = positions
    return out


def _line_poses(a: np.ndarray, b: np.ndarray, n: int, R: np.ndarray) -> np.ndarray:
    """(n + 1, 4, 4) poses with rotation ``R`` evenly spaced from position ``a`` to ``b``."""
    return _poses(a + np.linspace(0, 1, n + 1)[:, None] * (b - a), R)


def _jaw_sweeps(g: GripperBody, pre: np.ndarray, T: np.ndarray,
                path: list[tuple[np.ndarray, np.ndarray]], open_w: float) -> list[Sweep]:
    """A parallel-jaw trial's planned motion: the approach (jaws at ``open_w``), the fingers
    closing on nothing at the grasp, and the lift / shake / hold ``path`` with the target carried
    and the jaws anywhere between ``open_w`` and ``min_width`` (three openings, each query
    widened by the finger travel to the nearest of them)."""
    lo = g.spec.min_width
    n = 40
    approach = _line_poses(pre[:3, 3], T[:3, 3], n, T[:3, :3])
    closing = np.linspace(open_w, lo, n + 1)
    after = _poses(np.stack([p for p, _ in path]), np.stack([R for _, R in path]))
    sweeps = [Sweep(approach, np.full(n + 1, open_w)),
              Sweep(np.repeat(T[None], n + 1, axis=0), closing)]
    widths = np.linspace(open_w, lo, 3)
    slack = (open_w - lo) / 8
    sweeps += [Sweep(after, np.full(len(after), w), carried=True, slack=slack) for w in widths]
    return sweeps


def _cup_path(start: np.ndarray, cfg: DynamicsConfig, dt: float, move: np.ndarray
              ) -> list[np.ndarray]:
    """Suction wrist positions after attaching at ``start``: hold 50 ms, lift, move, hold."""
    lifted = start + np.array([0.0, 0.0, cfg.lift_height])
    path = [start] * _steps(0.05, dt)
    path += [start + s * (lifted - start) for s in _min_jerk(_steps(cfg.lift_duration, dt))]
    path += [lifted + s * move for s in _min_jerk(_steps(cfg.move_duration, dt))]
    path += [lifted + move] * _steps(cfg.hold_duration, dt)
    return path



def close_jaws(ctx: TrialContext, g: GripperBody, T: np.ndarray, body: int, open_w: float,
               recheck: bool) -> bool:
    """Make the target weightless and close the jaws until they stall; True when the trial is
    decided ``empty`` on the way (fast path only: the jaws shut to within ``cfg.closed_gap`` of
    the joint limit with at most one finger touching the target, or with ``recheck`` the target
    was pushed out of the closing fingers' way and came to rest)."""
    cfg, dt, fast = ctx.cfg, ctx.dt, ctx.planner is not None
    ctx.float_target(body)
    ctx.solver_phase("closing")
    g.close()
    still = 0
    every = max(1, cfg.check_interval)
    travel = (open_w - g.spec.min_width) / 2
    shut = g.spec.min_width + cfg.closed_gap     # fast path: jaws this closed hold nothing
    closed = False
    for k in range(_steps(travel / FINGER_SPEED + 0.2, dt)):
        ctx.step()
        # at the joint limit the fingers jitter (motor vs limit) instead of stalling; jaws
        # that shut on a target both fingers touch are pinching a thin part of it (or have
        # pressed into it): that may hold, so only jaws shut with a finger off it are empty
        closed = fast and g.width() <= shut and min(g.contacts_with(body)) == 0
        speed = g.width_speed() if fast and cfg.stall_on_width else g.finger_speed()
        still = still + 1 if k >= 6 and (closed or speed < 0.005) else 0
        if still >= 6:
            break
        if fast and recheck and k % every == every - 1 and _jaws_miss(ctx, T, body):
            return True
    return closed

def run_parallel_jaw(ctx: TrialContext, T: np.ndarray, target_id: int, open_w: float) -> dict:
    """One parallel-jaw trial; ``T`` is the body pose (fingertips at x = 0)."""
    cfg, g, dt = ctx.cfg, ctx.gripper, ctx.dt
    body = ctx.world.bodies[target_id]
    fast = ctx.planner is not None
    x = T[:3, 0]
    pre = T.copy()
    pre[:3, 3] -= x * cfg.pregrasp_distance
    top = T.copy()
    top[2, 3] += cfg.lift_height
    # after closing: lift, shake, hold (wrist targets; fixed before the trial)
    path: list[tuple[np.ndarray, np.ndarray]] = []
    for s in _min_jerk(_steps(cfg.lift_duration, dt)):
        path.append((T[:3, 3] + s * (top[:3, 3] - T[:3, 3]), T[:3, :3]))
    if cfg.shake:
        for dp, R in _shake_offsets(_steps(cfg.shake_duration, dt), dt, cfg):
            path.append((top[:3, 3] + dp, T[:3, :3] @ R))
    path.extend([(top[:3, 3], T[:3, :3])] * _steps(cfg.hold_duration, dt))
    boxes = sweeps = None
    if fast:
        sweeps = _jaw_sweeps(g, pre, T, path, open_w)
        if cfg.freeze_when_clear:
            wiggle = cfg.shake_translation * 2 + cfg.shake_rotation * ctx.planner.reach \
                if cfg.shake else 0.0
            boxes = ctx.planner.sweep_boxes(body, pre, T, top, wiggle, np.zeros(3))
    z0 = ctx.begin(body, sweeps, T)
    ctx.jaw_friction(body)
    g.place(pre, open_w)
    quat = matrix_to_pose(T)[1]
    length = cfg.pregrasp_distance
    if fast:
        length -= _skip_free_approach(ctx, pre, x, length, open_w)
    for s in _min_jerk(_steps(length / cfg.approach_speed, dt)):
        g.drive(pre[:3, 3] + s * (T[:3, 3] - pre[:3, 3]), quat)
        ctx.step()
    rel0 = None

    def finish(reason: str) -> dict:
        lc, rc = g.contacts_with(body)
        rel = np.linalg.inv(g.pose()) @ ctx.body_pose(body)
        slip = float(np.linalg.norm(rel[:3, 3] - rel0[:3, 3])) if rel0 is not None \
            else float("nan")
        return ctx.outcome(body, z0, reason, slip=slip, contacts=(lc, rc), width=g.width())

    if fast and cfg.miss_check and _jaws_miss(ctx, T, body):
        return finish("empty")
    if close_jaws(ctx, g, T, body, open_w, recheck=cfg.miss_recheck):
        return finish("empty")
    ctx.solver_phase("hold")
    ctx.release(body)
    ctx.step(_steps(0.05, dt))
    left, right = g.contacts_with(body)
    held = left > 0 and right > 0
    T_g0 = g.pose()
    rel0 = np.linalg.inv(T_g0) @ ctx.body_pose(body)
    if fast and not held:
        return finish("empty")
    rots = np.stack([R for _, R in path])
    quats = quaternions(rots)
    wrist = np.stack([p for p, _ in path])
    every = max(1, cfg.check_interval)
    empty_steps = 0
    lifted = not (fast and cfg.freeze_lifted)    # True: nothing left to freeze below the grip
    for k, (pos, _) in enumerate(path):
        g.drive(pos, quats[k])
        ctx.step()
        if fast and k % every == every - 1:
            empty_steps = empty_steps + every if sum(g.contacts_with(body)) == 0 else 0
            if empty_steps >= cfg.drop_steps:
                return finish("dropped")
            if not lifted:
                lifted = ctx.freeze_below(body, _floor(ctx, body, wrist[k + 1:], rots[k + 1:]))
            if cfg.freeze_when_clear:
                ctx.freeze_clear(body, boxes[2])
    left, right = g.contacts_with(body)
    if left > 0 and right > 0:
        return finish("success")
    return finish("dropped" if held else "empty")


def run_suction(ctx: TrialContext, T: np.ndarray, target_id: int, _w: float = 0.0) -> dict:
    """One suction trial; ``T`` is the cup pose (x = approach, origin = lip centre)."""
    cfg, g, dt = ctx.cfg, ctx.gripper, ctx.dt
    spec = g.spec
    body = ctx.world.bodies[target_id]
    fast = ctx.planner is not None
    x = T[:3, 0]
    pre = T.copy()
    pre[:3, 3] -= x * cfg.pregrasp_distance
    end = T[:3, 3] + x * cfg.approach_overshoot
    move = np.array([cfg.move_distance, 0.0, 0.0])
    top = T.copy()
    top[2, 3] += cfg.lift_height
    boxes = sweeps = None
    if fast:
        n = _steps((cfg.pregrasp_distance + cfg.approach_overshoot) / cfg.approach_speed, dt)
        approach = _line_poses(pre[:3, 3], end, n, T[:3, :3])
        after = _poses(np.array(_cup_path(T[:3, 3], cfg, dt, move)), T[:3, :3])
        sweeps = [Sweep(approach, np.zeros(0)), Sweep(after, np.zeros(0), carried=True)]
        if cfg.freeze_when_clear:
            boxes = ctx.planner.sweep_boxes(body, pre, T, top, 0.01, move)
    z0 = ctx.begin(body, sweeps, T)
    g.place(pre)
    quat = matrix_to_pose(T)[1]
    length = cfg.pregrasp_distance + cfg.approach_overshoot
    if fast:
        length -= _skip_free_approach(ctx, pre, x, length, None)
    n_app = _steps(length / cfg.approach_speed, dt)
    touched = False
    for k in range(1, n_app + 1):
        g.drive(pre[:3, 3] + (end - pre[:3, 3]) * (k / n_app), quat)
        ctx.step()
        if g.contacts_with(body)[0] > 0:
            touched = True
            break
    nan = float("nan")
    if not touched:
        return ctx.outcome(body, z0, "no_contact", contacts=(0, 0), max_force=nan, max_bend=nan)
    T_cup = g.pose()
    pos, quat = matrix_to_pose(T_cup)
    g.drive(pos, quat)
    n_local = ctx.surface_normal(body, T_cup[:3, 3])
    R_mesh = ctx.mesh_pose(body)[:3, :3]
    bend0 = _angle(T_cup[:3, 0], -(R_mesh @ n_local))
    if bend0 > spec.bend_limit:
        return ctx.outcome(body, z0, "tilt", contacts=(1, 0), max_force=0.0, max_bend=bend0)
    ctx.solver_phase("hold")
    ctx.release(body)          # dynamic before the joint exists, as in clutter mode
    child = np.linalg.inv(ctx.body_pose(body)) @ T_cup
    cpos, cquat = matrix_to_pose(child)
    cid = pb.createConstraint(g.body, -1, body, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], cpos,
                              childFrameOrientation=cquat, physicsClientId=ctx.c)
    pb.changeConstraint(cid, maxForce=3.0 * spec.force_limit, physicsClientId=ctx.c)
    ctx.constraints.append(cid)
    pb.setCollisionFilterPair(g.body, body, -1, -1, 0, physicsClientId=ctx.c)
    ctx.filtered.append(body)
    # bellows compliance: the peel moment force_limit x cup_radius bends the cup by bend_limit
    k_bend = spec.force_limit * spec.cup_radius / spec.bend_limit
    path = _cup_path(T_cup[:3, 3].copy(), cfg, dt, move)
    max_f, max_b, reason = 0.0, bend0, "success"
    every = max(1, cfg.check_interval)
    wrist = np.array(path)
    rots = np.broadcast_to(T_cup[:3, :3], (len(path), 3, 3))
    lifted = not (fast and cfg.freeze_lifted)    # True: nothing left to freeze below the cup
    for k, p in enumerate(path):
        g.drive(p, quat)
        ctx.step()
        if reason != "success":
            continue
        if fast and cfg.freeze_when_clear and k % every == every - 1:
            ctx.freeze_clear(body, boxes[2])
        if not lifted and k % every == every - 1:
            lifted = ctx.freeze_below(body, _floor(ctx, body, wrist[k + 1:], rots[k + 1:]))
        state = pb.getConstraintState(cid, physicsClientId=ctx.c)
        f = float(np.linalg.norm(state[:3]))
        R_mesh = ctx.mesh_pose(body)[:3, :3]
        bend = _angle(g.pose()[:3, 0], -(R_mesh @ n_local)) + float(np.linalg.norm(state[3:6])) \
            / k_bend
        max_f, max_b = max(max_f, f), max(max_b, bend)
        if f > spec.force_limit or bend > spec.bend_limit:
            reason = "force" if f > spec.force_limit else "bend"
            pb.removeConstraint(cid, physicsClientId=ctx.c)
            ctx.constraints.remove(cid)
            if fast:
                break
    rel = np.linalg.inv(g.pose()) @ ctx.body_pose(body)
    rel0 = child if reason == "success" else rel
    slip = float(np.linalg.norm(np.linalg.inv(rel0)[:3, 3] - np.linalg.inv(rel)[:3, 3]))
    return ctx.outcome(body, z0, reason, contacts=(g.contacts_with(body)[0], 0),
                       max_force=max_f, max_bend=max_b, slip=slip)
