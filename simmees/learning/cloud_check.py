"""Model-free checks of parallel-jaw grasps against the observed cloud (numpy, no physics).

A network's grasp is only useful if the gripper fits where it is put; the dataset's analytic
check (:func:`simmees.generation.analytic.collision.check_gripper_collision`) needs the scene's
meshes, which a predictor does not have. :class:`CloudGraspCheck` applies the same two tests to
what a camera sees (GraspNet-baseline's ``ModelFreeCollisionDetector`` idea):

- **collision**: no observed point lies deeper than ``clearance`` inside any convex piece of the
  gripper's links (palm and both fingers, the detailed model the evaluator uses, at the grasp's
  width and depth), and no piece reaches below the ground plane (world z = 0, known from the
  camera pose, as the baselines use it);
- **closing region**: at least ``min_region_points`` observed points above the ground
  (world z > :data:`GROUND_Z`) lie in the box the pads
  sweep when closing (:meth:`~simmees.assets.end_effectors.EndEffector.closing_region`).

The cloud is one view: hidden surfaces are not checked, so a grasp that passes can still
collide; one that fails hits what the camera saw. Frames: the cloud and the poses in the camera
frame (m); a pose's x approaches, y closes, origin at the surface point, fingertips at
x = depth (docs/conventions.md).
"""

from __future__ import annotations

import numpy as np

from simmees.assets.end_effectors import EndEffector, get_end_effector

__all__ = ["CloudGraspCheck", "GROUND_Z"]

#: m: observed points this low are the ground (the predictors' and baselines' rule)
GROUND_Z = 0.004


class CloudGraspCheck:
    """Collision and closing-region checks of parallel-jaw poses against one frame's cloud.

    Args:
        end_effector: a parallel-jaw gripper (name or :class:`EndEffector`).
        points: (N, 3) float observed points, camera frame (m), ground included or not.
        cam_pose: (4, 4) T_world_camera (for the ground plane z = 0).
        clearance: a point counts as inside a piece only this far (m) past its faces (depth
            noise and points on the surface the fingers touch are not collisions).
        min_region_points: observed points the closing region must hold.
    """

    def __init__(self, end_effector: str | EndEffector, points: np.ndarray, cam_pose: np.ndarray,
                 clearance: float = 0.0, min_region_points: int = 5) -> None:
        ee = get_end_effector(end_effector) if isinstance(end_effector, str) else end_effector
        if ee.is_suction:
            raise ValueError(f"{ee.name} is a suction cup; CloudGraspCheck is for parallel jaws")
        self.ee = ee
        self.points = np.asarray(points, np.float64).reshape(-1, 3)
        self.cam_pose = np.asarray(cam_pose, np.float64)
        self.clearance = float(clearance)
        self.min_region_points = int(min_region_points)
        #: points above the ground (world z > ``GROUND_Z``): only these fill a closing region
        self.above = self.points @ self.cam_pose[2, :3] + self.cam_pose[2, 3] > GROUND_Z
        # per link: its convex pieces' stacked face planes (normal · q <= offset inside), the
        # pieces' bounds in that stack, and every vertex (for the ground test)
        self.links: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        for link, pieces in ee.canonical_parts().items():
            normals, offsets, verts = [], [], []
            for m in pieces:
                n = np.asarray(m.face_normals, np.float64)
                normals.append(n)
                offsets.append(np.einsum("fi,fi->f", n, np.asarray(m.triangles)[:, 0]))
                verts.append(np.asarray(m.vertices, np.float64))
            v = np.concatenate(verts)
            bounds = np.cumsum([0] + [len(n) for n in normals])   # piece k: faces [b_k, b_k+1)
            self.links[link] = (np.concatenate(normals), np.concatenate(offsets), bounds, v)

    def _offsets(self, widths: np.ndarray, depths: np.ndarray) -> dict[str, np.ndarray]:
        zero = np.zeros(len(widths))
        return {"palm": np.stack([depths, zero, zero], 1),
                "left_finger": np.stack([depths, widths / 2, zero], 1),
                "right_finger": np.stack([depths, -widths / 2, zero], 1)}

    def check(self, poses: np.ndarray, widths: np.ndarray | float | None = None,
              depths: np.ndarray | float | None = None, batch: int = 32) -> np.ndarray:
        """(n,) bool: pose passes both checks. ``poses`` (n, 4, 4) T_camera_grasp, ``widths``
        (n,) openings (default the largest), ``depths`` (n,) m (default 0); ``batch`` poses
        are transformed at once (memory ~ batch x N x 24 bytes)."""
        P = np.asarray(poses, np.float64).reshape(-1, 4, 4)
        n = len(P)
        s = self.ee.spec
        w = np.broadcast_to(np.asarray(s.max_width if widths is None else widths, float),
                            (n,)).astype(np.float64)
        d = np.broadcast_to(np.asarray(0.0 if depths is None else depths, float),
                            (n,)).astype(np.float64)
        ok = np.ones(n, bool)
        if n == 0:
            return ok
        R = P[:, :3, :3]
        offsets = self._offsets(w, d)
        Rw = self.cam_pose[:3, :3] @ R              # (n, 3, 3) world rotation of each grasp
        for link, (_, _, _, v) in self.links.items():
            t = P[:, :3, 3] + np.einsum("nij,nj->ni", R, offsets[link])
            z = np.einsum("nj,vj->nv", Rw[:, 2], v) + (self.cam_pose[2, :3] @ t.T)[:, None] \
                + self.cam_pose[2, 3]
            ok &= z.min(axis=1) >= 0.0
        if not len(self.points):
            return ok & (self.min_region_points <= 0)
        for a in range(0, n, batch):
            sl = slice(a, min(n, a + batch))
            todo = np.flatnonzero(ok[sl]) + a
            if not len(todo):
                continue
            # every observed point in each grasp's frame: (b, N, 3)
            q = np.einsum("nj,bjk->bnk", self.points, R[todo]) \
                - np.einsum("bj,bjk->bk", P[todo, :3, 3], R[todo])[:, None]
            region = (q[..., 0] >= (d[todo] - s.pad_length)[:, None]) \
                & (q[..., 0] <= d[todo][:, None]) & (np.abs(q[..., 1]) <= w[todo][:, None] / 2) \
                & (np.abs(q[..., 2]) <= s.pad_height / 2) & self.above[None]
            ok[todo] &= region.sum(axis=1) >= self.min_region_points
            for link, (normals, off, bounds, v) in self.links.items():
                ql = q - offsets[link][todo][:, None]
                lo, hi = v.min(axis=0) + self.clearance, v.max(axis=0) - self.clearance
                box = np.all((ql > lo) & (ql < hi), axis=-1)           # (b, N)
                for j in np.flatnonzero(box.any(axis=1) & ok[todo]):
                    pts = ql[j, box[j]]
                    out = pts @ normals.T - off      # (m, faces): > 0 on a face's outer side
                    # inside a piece: more than ``clearance`` behind every one of its faces
                    if any((out[:, lo_f:hi_f].max(axis=1) < -self.clearance).any()
                           for lo_f, hi_f in zip(bounds[:-1], bounds[1:], strict=True)):
                        ok[todo[j]] = False
        return ok
