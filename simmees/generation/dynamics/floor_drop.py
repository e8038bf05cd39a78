"""The authors' parallel-jaw trial: the gripper stays put and the floor drops away.

The released Sim-Grasp code (``/work/shared/reference.md``, "The paper's authors' public code")
does not lift the gripper: it closes the jaws on the target, keeps the gripper still and lowers
the ground ~20 cm over 1 s, so every object of the pile falls with the floor around the held one;
the trial succeeds when the target fell at most 10 cm. Selected by
``DynamicsConfig.jaw_trial = "floor_drop"`` (``"lift"``: :func:`.scripts.run_parallel_jaw`).

Script: pre-grasp ``pregrasp_distance`` back along the approach → grasp pose → close (as the lift
trial) → hold the wrist at the grasp pose while the ground plane is moved down linearly by
``floor_drop_distance`` over ``floor_drop_duration`` → ``hold_duration`` more → judge.

Fast path (``DynamicsConfig.fast``): the free-space approach skip, the miss check before closing,
the "jaws shut on nothing" and "not between both fingers after closing" early exits, and an early
``dropped`` once the target has fallen past the limit with no finger touching it. No object is
frozen: freezing (:mod:`.freezing`) assumes that whatever the gripper's motion does not reach
stays at rest on the ground, but here the ground moves, so every object falls; a frozen (mass 0)
neighbour would hang in mid-air and could keep propping up the target or a neighbour pressing on
it. (Moving frozen bodies down with the floor would be nearly right for objects lying on the
ground far away, wrong for the ones on top of others; not worth the risk here.)

:func:`scale_masses` gives the parallel-jaw trial world its own density when the pile was settled
with another (``DynamicsConfig.jaw_mass_scale``; the authors: 50 kg/m³ for grasp scenes, 100 for
suction scenes).
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from simmees.generation.dynamics.context import TrialContext
from simmees.generation.dynamics.scripts import (
    _jaws_miss,
    _min_jerk,
    _skip_free_approach,
    _steps,
    close_jaws,
)
from simmees.generation.physics import matrix_to_pose

__all__ = ["run_floor_drop", "scale_masses", "ground_height"]


def ground_height(ctx: TrialContext) -> float:
    """z (m) of the ground plane now."""
    return float(pb.getBasePositionAndOrientation(ctx.world.ground, physicsClientId=ctx.c)[0][2])


def _set_ground(ctx: TrialContext, z: float) -> None:
    """Move the static ground plane to height ``z`` (a static body is moved by resetting its
    pose; the contacts with it are recomputed at the next step)."""
    pb.resetBasePositionAndOrientation(ctx.world.ground, [0.0, 0.0, float(z)], [0, 0, 0, 1],
                                       physicsClientId=ctx.c)


def scale_masses(client: int, bodies: list[int], factor: float) -> None:
    """Multiply the mass and inertia of every body by ``factor`` (uniform density change).

    A pile of one uniform density at rest stays at rest under any other: every gravity, contact
    and friction force scales with the same factor, so the settled poses of a scene built with
    the suction density serve the grasp density too.
    """
    if factor == 1.0:
        return
    for b in bodies:
        info = pb.getDynamicsInfo(b, -1, physicsClientId=client)
        pb.changeDynamics(b, -1, mass=info[0] * factor,
                          localInertiaDiagonal=[v * factor for v in info[2]],
                          physicsClientId=client)


def run_floor_drop(ctx: TrialContext, T: np.ndarray, target_id: int, open_w: float) -> dict:
    """One floor-drop parallel-jaw trial; ``T`` is the body pose (fingertips at x = 0).

    Returns the :class:`~simmees.generation.dynamics.trials.TrialResult` fields; ``lift`` is the
    target's rise (negative: it fell) and ``success`` is ``-lift <= cfg.floor_fall_limit``.
    Reasons: ``success``, ``dropped`` (between both fingers after closing, then fell farther
    than the limit), ``empty`` (not between both fingers after closing and fell farther; the
    fast path stops at once when not between both fingers after closing).
    """
    cfg, g, dt = ctx.cfg, ctx.gripper, ctx.dt
    body = ctx.world.bodies[target_id]
    fast = ctx.planner is not None
    x = T[:3, 0]
    pre = T.copy()
    pre[:3, 3] -= x * cfg.pregrasp_distance
    z0 = ctx.begin(body)           # no sweeps: nothing is frozen (module docstring)
    ctx.jaw_friction(body)
    g.place(pre, open_w)
    quat = matrix_to_pose(T)[1]
    length = cfg.pregrasp_distance
    if fast:
        length -= _skip_free_approach(ctx, pre, x, length, open_w)
    for s in _min_jerk(_steps(length / cfg.approach_speed, dt)):
        g.drive(pre[:3, 3] + s * (T[:3, 3] - pre[:3, 3]), quat)
        ctx.step()
    rel0: list[np.ndarray] = []
    held_after_close = [False]

    def finish(reason: str) -> dict:
        lc, rc = g.contacts_with(body)
        rel = np.linalg.inv(g.pose()) @ ctx.body_pose(body)
        slip = float(np.linalg.norm(rel[:3, 3] - rel0[0][:3, 3])) if rel0 else float("nan")
        lift = float(ctx.body_pose(body)[2, 3] - z0)
        if reason == "success" and -lift > cfg.floor_fall_limit:
            reason = "dropped" if rel0 and held_after_close[0] else "empty"
        out = dict(success=reason == "success", reason=reason, lift=lift,
                   frozen=len(ctx.frozen), steps=ctx.n_steps, slip=slip, contacts=(lc, rc),
                   width=g.width())
        _set_ground(ctx, 0.0)      # restoreState brings it back too; this keeps ctx clean now
        ctx.end()
        return out

    if fast and cfg.miss_check and _jaws_miss(ctx, T, body):
        return finish("empty")
    if close_jaws(ctx, g, T, body, open_w, recheck=False):
        return finish("empty")
    ctx.solver_phase("hold")
    ctx.release(body)
    g.drive(T[:3, 3], quat)
    ctx.step(_steps(0.05, dt))
    left, right = g.contacts_with(body)
    held = left > 0 and right > 0
    held_after_close[0] = held
    rel0.append(np.linalg.inv(g.pose()) @ ctx.body_pose(body))
    if fast and not held:
        return finish("empty")
    # the floor goes down linearly; the wrist is held where it closed
    hold = g.pose()
    hpos, hquat = matrix_to_pose(hold)
    n_drop = _steps(cfg.floor_drop_duration, dt)
    every = max(1, cfg.check_interval)
    for k in range(n_drop + _steps(cfg.hold_duration, dt)):
        _set_ground(ctx, -cfg.floor_drop_distance * min(1.0, (k + 1) / n_drop))
        g.drive(hpos, hquat)
        ctx.step()
        if fast and k % every == every - 1 and \
                z0 - ctx.body_pose(body)[2, 3] > cfg.floor_fall_limit \
                and sum(g.contacts_with(body)) == 0:
            return finish("dropped")      # out of the jaws and past the limit: it only falls on
    # the authors' criterion: the fall alone (a target wedged without both fingers counts)
    return finish("success")
