"""Which objects of a settled pile may be frozen (made static) for one dynamics trial.

The fast path of :func:`simmees.generation.dynamics.simulate_grasps` freezes, per trial, the
objects that cannot take part in it (``changeDynamics(mass=0)``, undone afterwards). The rule lives
here, apart from the trial scripts, so it can be read and tested on its own; see docs/dynamics.md.
All quantities are in the world frame, metres.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pybullet as pb

from simmees.generation.gripper_body import GripperBody
from simmees.generation.world import World

__all__ = ["FreezePlanner", "aabb", "transform_points"]

#: bodies closer than this (m) count as touching in the contact graph
CONTACT_GAP = 0.005


def aabb(points: np.ndarray) -> np.ndarray:
    """(2, 3) [min, max] corners of the points (M, 3)."""
    return np.stack([points.min(axis=0), points.max(axis=0)])


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (M, 3) mapped by the (4, 4) transform ``T``."""
    return pts @ T[:3, :3].T + T[:3, 3]


class FreezePlanner:
    """The dynamic set of one trial; everything else may be frozen.

    Built once per world from the trial start state: each body's AABB and centre-of-mass height,
    and the contact graph (pairs closer than :data:`CONTACT_GAP`, with the height of their
    closest points). For a trial the dynamic set is:

    * the target and its contact chain: contacts, and contacts of contacts, up to
      ``contact_depth`` hops;
    * every object whose AABB comes within ``margin`` of the gripper's (and the lifted
      target's) swept boxes;
    * every ``unsettled`` object (it moved during the warm-up, so it is not at rest);
    * transitively, every object that rests on a dynamic one (its centre of mass is above their
      contact): it loads or rides on what moves.

    Args:
        world: the pybullet world, at the trial start state.
        gripper: the trial's gripper body (its convex parts bound the swept volume).
        margin: clearance (m) around the swept boxes.
        contact_depth: hops along the contact graph from the target that stay dynamic (≥ 1).
        unsettled: body ids never frozen.
    """

    def __init__(self, world: World, gripper: GripperBody, margin: float = 0.02,
                 contact_depth: int = 2, unsettled: Iterable[int] = ()) -> None:
        c = world.client
        self.margin = float(margin)
        self.contact_depth = max(1, int(contact_depth))
        self.unsettled = set(unsettled)
        self.bodies = sorted(world.bodies.values())
        self.aabb = {b: np.array(pb.getAABB(b, physicsClientId=c)) for b in self.bodies}
        self.com_z = {b: pb.getBasePositionAndOrientation(b, physicsClientId=c)[0][2]
                      for b in self.bodies}
        self.edges: dict[int, dict[int, float]] = {b: {} for b in self.bodies}
        for i, a in enumerate(self.bodies):
            for b in self.bodies[i + 1:]:
                lo = np.maximum(self.aabb[a][0], self.aabb[b][0])
                hi = np.minimum(self.aabb[a][1], self.aabb[b][1])
                if np.any(lo > hi + CONTACT_GAP):
                    continue
                pts = pb.getClosestPoints(a, b, CONTACT_GAP, physicsClientId=c)
                if pts:
                    z = min(0.5 * (p[5][2] + p[6][2]) for p in pts)
                    self.edges[a][b] = self.edges[b][a] = z
        parts = gripper.ee.convex_parts(width=None if gripper.is_suction else
                                        gripper.spec.max_width)
        #: (M, 3) gripper convex-part vertices in the grasp frame (jaws fully open)
        self.gripper_points = np.concatenate([m.vertices for ps in parts.values() for m in ps])
        #: largest distance (m) of a gripper vertex from the grasp origin
        self.reach = float(np.linalg.norm(self.gripper_points, axis=1).max())

    def contact_chain(self, target: int) -> set[int]:
        """The target and every body within ``contact_depth`` contact hops of it."""
        chain, frontier = {target}, {target}
        for _ in range(self.contact_depth):
            frontier = {b for a in frontier for b in self.edges[a]} - chain
            chain |= frontier
        return chain

    def dynamic_set(self, target: int, boxes: list[np.ndarray]) -> set[int]:
        """Body ids that stay dynamic for a trial on ``target`` sweeping ``boxes`` ((2, 3) each)."""
        m = self.margin
        dyn = self.contact_chain(target) | (self.unsettled & set(self.bodies))
        for b in self.bodies:
            lo, hi = self.aabb[b]
            if any(np.all(lo <= box[1] + m) and np.all(hi >= box[0] - m) for box in boxes):
                dyn.add(b)
        todo = list(dyn)
        while todo:
            a = todo.pop()
            for b, z in self.edges[a].items():
                if b not in dyn and self.com_z[b] > z:
                    dyn.add(b)
                    todo.append(b)
        return dyn

    def frozen_set(self, target: int, boxes: list[np.ndarray]) -> list[int]:
        """Body ids that may be frozen (sorted), the complement of :meth:`dynamic_set`."""
        dyn = self.dynamic_set(target, boxes)
        return [b for b in self.bodies if b not in dyn]

    def sweep_boxes(self, target: int, start: np.ndarray, grasp: np.ndarray, top: np.ndarray,
                    wiggle: float, move: np.ndarray) -> list[np.ndarray]:
        """World AABBs (2, 3) swept by the gripper and the carried target.

        Args:
            target: target body id.
            start, grasp, top: (4, 4) gripper poses at the pre-grasp, the grasp and the top of
                the lift.
            wiggle: extra half-size (m) of the box around the top (shake amplitude).
            move: (3,) travel (m) after the lift (suction's sideways move).

        Returns:
            [start → grasp, grasp → top (target carried up), around the top incl. ``move``].
        """
        g = self.gripper_points
        tb = self.aabb[target].copy()
        lift = top[:3, 3] - grasp[:3, 3]
        approach = aabb(np.concatenate([transform_points(start, g), transform_points(grasp, g)]))
        up = aabb(np.concatenate([transform_points(grasp, g), transform_points(top, g), tb,
                                  tb + lift]))
        at_top = np.concatenate([transform_points(top, g), tb + lift])
        after = aabb(np.concatenate([at_top, at_top + move]))
        after[0] -= wiggle
        after[1] += wiggle
        return [approach, up, after]
