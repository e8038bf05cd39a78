"""Model-free checks of suction contacts against the observed depth image (no physics).

A network's suction point is only useful if the cup seals where it is put; the dataset's
analytic check (the spider-web seal of :class:`~simmees.generation.analytic.seal.SpiderWebSeal`
and the cup's approach check) casts rays onto the scene's meshes, which a predictor does not
have. :class:`DepthSealCheck` casts the *same* rays, with the same code, onto the surface the
camera saw: the depth image as a triangulated height field (:func:`depth_surface`), world frame.

- **approach**: the dataset's approach check
  (:func:`~simmees.generation.analytic.collision.check_cup_approach`, as ``SealConfig.
  approach_check`` names it: the cup and its shaft swept back along the normal, or the lip
  ring's rays along it) meets nothing seen within ``SealConfig.approach_clearance``;
- **seal**: the 15 × 64 spider web projected along −n lands on the seen surface of objects,
  not on the ground plane (world z = 0; the seen ground, z <= ``GROUND_Z``, is left out of the
  surface), and no spring changes length by more than ``SealConfig.max_spring_strain``.

Neighbouring pixels are joined across depth jumps too: an occluding edge becomes a steep
"curtain" standing for what the camera could not see behind it, which fails a seal that spans
it (as the step it hides would) and stops the approach (a wall seen at a grazing angle is such a
jump as well, and must stop it).

What the camera cannot see is not checked (a rim or a neighbour hidden behind the target, the
surface's far side), and without segmentation a neighbour that touches the target flush counts
as the target; so a contact that passes may still leak, one that fails leaks on what was seen.
Frames: points and normals in the camera frame (m, OpenCV), normals outward (toward the camera).
"""

from __future__ import annotations

import numpy as np
import trimesh

from simmees.assets.end_effectors import EndEffector, get_end_effector
from simmees.config import CollisionConfig, SealConfig
from simmees.generation.analytic.collision import check_cup_approach, suction_approach_set
from simmees.generation.analytic.geometry import SceneGeometry
from simmees.generation.analytic.seal import SpiderWebSeal
from simmees.learning.cloud_check import GROUND_Z
from simmees.pinhole import backproject

__all__ = ["DepthSealCheck", "depth_surface"]

#: instance id of :func:`depth_surface`'s mesh in the check's ray scene
SEEN = 1


def depth_surface(depth: np.ndarray, K: np.ndarray, cam_pose: np.ndarray,
                  max_jump: float | None = None, bounds: np.ndarray | None = None
                  ) -> trimesh.Trimesh:
    """The objects' surface a depth image shows, as a triangle mesh, world frame (m).

    ``depth`` (H, W) z-depth (m, 0 = no return), ``K`` (3, 3), ``cam_pose`` (4, 4)
    T_world_camera. Each 2 × 2 block of pixels with returns gives two triangles (with
    ``max_jump``, only where its depths differ by at most ``max_jump`` × its nearest depth:
    occluding edges left open). Triangles whose three corners lie on the ground (world z <=
    ``GROUND_Z``) are left out (:class:`DepthSealCheck` adds the ground as a plane), and with
    ``bounds`` ((2, 3) world min and max corners) so are those with no such corner inside that
    box. The mesh keeps only the vertices it uses (an image with nothing above the ground
    gives an empty mesh)."""
    d = np.asarray(depth, np.float64)
    h, w = d.shape
    v, u = np.divmod(np.arange(h * w), w)
    world = backproject(u.astype(np.float64), v.astype(np.float64), d.ravel(),
                        np.asarray(K, np.float64))
    T = np.asarray(cam_pose, np.float64)
    world = world @ T[:3, :3].T + T[:3, 3]
    flat = d.ravel()
    lift = (flat > 0) & (world[:, 2] > GROUND_Z)      # a return above the ground
    if bounds is not None:
        lo, hi = np.asarray(bounds, np.float64)
        lift &= np.all((world >= lo) & (world <= hi), axis=1)
    idx = np.arange(h * w).reshape(h, w)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, e = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, e], 1)])
    tris = tris[lift[tris].any(axis=1)]
    z = flat[tris]                                     # (T, 3) depths of the corners
    near = z.min(axis=1)
    keep = near > 0
    if max_jump is not None:
        keep &= z.max(axis=1) - near <= max_jump * near
    used, inverse = np.unique(tris[keep], return_inverse=True)
    return trimesh.Trimesh(world[used], inverse.reshape(-1, 3), process=False, validate=False)


class DepthSealCheck:
    """The cup's approach and spider-web seal checks on one frame's depth image.

    Args:
        end_effector: a suction cup (name or :class:`EndEffector`).
        depth: (H, W) float z-depth image (m, 0 = no return) of the frame.
        K: (3, 3) intrinsics; cam_pose: (4, 4) T_world_camera.
        seal: the seal model's settings (rings, vertices, strain limit, ray start, approach
            check and clearance); default :class:`~simmees.config.SealConfig` — pass the
            dataset's own (``config_from_manifest(...).seal``).
        tolerance: the swept approach check's collision tolerance (m; the dataset's
            ``collision.tolerance``).
        max_jump: leave depth steps larger than this fraction of the depth open
            (:func:`depth_surface`; default None: every step is bridged).
        around: (m, 3) camera-frame points that every contact to be checked lies within the
            box of (e.g. the cloud's object points): the surface is limited to that box grown
            by how far the checks look from a contact (the seal's rays, the approach check's
            swept cup or rays, and a centimetre) — the same verdicts for less memory and time;
            a contact outside it is refused. Default: the whole image.
    """

    def __init__(self, end_effector: str | EndEffector, depth: np.ndarray, K: np.ndarray,
                 cam_pose: np.ndarray, seal: SealConfig | None = None,
                 max_jump: float | None = None, around: np.ndarray | None = None,
                 tolerance: float = CollisionConfig.tolerance) -> None:
        ee = get_end_effector(end_effector) if isinstance(end_effector, str) else end_effector
        if not ee.is_suction:
            raise ValueError(f"{ee.name} is a parallel jaw; DepthSealCheck is for suction cups "
                             "(use CloudGraspCheck)")
        self.ee = ee
        self.config = seal or SealConfig()
        self.tolerance = float(tolerance)
        self.cam_pose = np.asarray(cam_pose, np.float64)
        R, t = self.cam_pose[:3, :3], self.cam_pose[:3, 3]
        self.box: np.ndarray | None = None   # (2, 3) world corners the contacts must lie in
        bounds = None
        if around is not None:
            a = np.asarray(around, np.float64).reshape(-1, 3) @ R.T + t
            if not len(a):
                raise ValueError("around holds no point")
            self.box = np.stack([a.min(axis=0), a.max(axis=0)])
            bounds = self.box + np.array([[-1.0], [1.0]]) * self._reach()
        # instance 1 = the objects' surface the camera saw, 0 = the ground plane z = 0 (known
        # from the camera pose, as the cloud check and the baselines use it): seal rays landing
        # there fail, an approach that meets it collides, as on the scene's meshes
        self.geometry = SceneGeometry([depth_surface(depth, K, cam_pose, max_jump, bounds)])
        self.seal = SpiderWebSeal.from_config(ee, self.config)

    def _reach(self) -> float:
        """m: how far from a contact the checks look — the seal rays (the lip radius and the
        rays' start above it), the approach (the swept cup and shaft's farthest vertex, or the
        lip ring's rays) — and a centimetre."""
        c, r = self.config, float(self.ee.spec.cup_radius)
        if c.approach_check == "ring_rays":
            approach = r + c.approach_clearance
        else:
            cset = suction_approach_set(self.ee, c.approach_clearance, tolerance=self.tolerance)
            approach = float(np.linalg.norm(cset.vertices["body"], axis=1).max())
        return max(r + c.ray_start_offset, approach) + 0.01

    def check(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(n,) bool: contact passes the approach and the seal check. ``points`` (n, 3),
        ``normals`` (n, 3) outward, camera frame (normalised here)."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        n = np.asarray(normals, np.float64).reshape(-1, 3)
        if not len(p):
            return np.zeros(0, bool)
        R, t = self.cam_pose[:3, :3], self.cam_pose[:3, 3]
        pw, nw = p @ R.T + t, n @ R.T
        if self.box is not None and not np.all((pw >= self.box[0] - 1e-6)
                                               & (pw <= self.box[1] + 1e-6)):
            raise ValueError("a contact lies outside the box of the points this check was "
                             "built around; build it with around= holding every contact")
        ok = check_cup_approach(self.geometry, self.ee, pw, nw, self.config, self.tolerance)
        if ok.any():
            ok[ok] = self.seal.evaluate(self.geometry, pw[ok], nw[ok], SEEN)
        return ok
