"""Per-frame rendering: pybullet rasterises the objects, numpy adds the ground and the colour.

pybullet (EGL plugin on Mesa, or the TinyRenderer fallback) gives the z-buffer and the segmentation
buffer of a visual-only world of the true triangle meshes. The ground z = 0 is *not* rasterised:
its depth is the exact ray/plane intersection, composited by a per-pixel z-test (a 40 m ground slab
cost more than all objects together in llvmpipe's shadow-map pass, measured). The RGB image is
shaded in numpy (ambient + Lambert + Blinn-Phong, light colour from its temperature) from the
instance albedo, camera-frame normals taken from the depth buffer itself (:func:`depth_normals`;
the ground's is exact) and, with ``shadow_samples`` > 0, soft shadows: occlusion rays against the
true meshes (:class:`MeshRaycaster`) from ``shadow_samples`` points of the light sphere, cast for
one pixel per 2x2 block and for every pixel whose block is not one surface. pybullet's own colour is
not used: the EGL path ignores ``lightColor`` and the ambient/diffuse/specular coefficients and its
shadow map lags one light change behind (a frame would depend on the previous frames, measured).
A frame is therefore a pure function of (scene, K, cam_pose, light, shadow_samples, shading).
Shadows default to off: they cost more CPU than the rest of a frame (docs/frames.md).
"""

from __future__ import annotations

import atexit
import hashlib
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as pb

from simmees._io import write_text_atomic
from simmees.config import CameraConfig
from simmees.generation import physics
from simmees.generation.cameras import SphereLight, projection_matrix, view_matrix
from simmees.generation.pointcloud import GROUND_HALF_EXTENT, MeshRaycaster

log = logging.getLogger(__name__)

__all__ = [
    "GROUND_RGB",
    "RenderWorld",
    "FrameRenderer",
    "instance_colors",
    "build_render_world",
    "visual_mesh_path",
    "renderer_client",
    "linearize_depth",
    "rasterize",
    "ground_depth",
    "depth_normals",
    "pixel_normals",
    "light_coefficients",
]

GROUND_RGB = (0.55, 0.53, 0.50)
BACKGROUND_RGB = (0.30, 0.30, 0.32)
#: shadow rays start this far (m) off the surface along its normal: covers the depth buffer's
#: error (depth-test bound: median <= 2 mm) so a surface does not shadow itself
SHADOW_BIAS = 2e-3
_CLIENTS: dict[str, int] = {}
_F32 = np.float32


def instance_colors(scene) -> dict[int, tuple[float, float, float, float]]:
    """instance id -> RGBA in [0, 1]: a colour fixed per library object (hash of its name), so an
    object looks the same in every scene."""
    import colorsys

    out = {}
    for inst in scene.instances:
        h = hashlib.sha256(inst.name.encode()).digest()
        hue, sat, val = h[0] / 255.0, 0.45 + 0.45 * h[1] / 255.0, 0.55 + 0.4 * h[2] / 255.0
        out[inst.instance_id] = (*colorsys.hsv_to_rgb(hue, sat, val), 1.0)
    return out


@dataclass
class RenderWorld:
    """A visual-only pybullet world of the objects: ``bodies`` instance id -> body id. The ground
    (instance 0) is analytic (:func:`ground_depth`), so it has no body."""

    client: int
    bodies: dict[int, int] = field(default_factory=dict)
    #: "egl" or "tiny": which rasteriser the client uses
    renderer: str = "egl"

    def instance_of_body(self) -> dict[int, int]:
        return {b: i for i, b in self.bodies.items()}


def visual_mesh_path(asset) -> Path:
    """The asset's true mesh as an OBJ in the cache (``render_meshes/<mesh hash>.obj``), written
    atomically once. The EGL plugin only renders meshes loaded from files."""
    from simmees.assets.library import cache_dir

    path = cache_dir() / "render_meshes" / f"{asset.mesh_hash[:32]}.obj"
    if not path.exists():
        import trimesh

        path.parent.mkdir(parents=True, exist_ok=True)
        mesh = asset.mesh
        text = trimesh.exchange.obj.export_obj(
            trimesh.Trimesh(mesh.vertices, mesh.faces, process=False),
            include_normals=False, include_color=False, include_texture=False, digits=10,
        )
        write_text_atomic(path, text)
    return path


def build_render_world(
    client: int, scene, library, colors: Mapping[int, Sequence[float]] | None = None
) -> RenderWorld:
    """Reset ``client`` and add one static visual-only body per instance (true mesh, settled pose).

    No collision shapes (rendering needs none; a collision-only plane makes pybullet 3.2.7 crash
    under the EGL plugin, measured) and no ground body (see the module docstring).
    """
    from simmees.generation.physics import matrix_to_pose

    colors = dict(colors or instance_colors(scene))
    c = client
    with physics.silence_stdout():  # a reset re-creates the EGL context, which prints from C
        pb.resetSimulation(physicsClientId=c)
    world = RenderWorld(client=c)
    for inst in scene.instances:
        vis = pb.createVisualShape(
            pb.GEOM_MESH,
            fileName=str(visual_mesh_path(library[inst.object_id])),
            meshScale=[inst.scale] * 3,
            rgbaColor=list(colors.get(inst.instance_id, (0.7, 0.7, 0.7, 1.0))),
            physicsClientId=c,
        )
        pos, quat = matrix_to_pose(inst.pose)
        world.bodies[inst.instance_id] = pb.createMultiBody(
            0, -1, vis, pos, quat, physicsClientId=c
        )
    return world


@atexit.register
def _close_clients() -> None:
    # unloading the EGL plugin at exit prints "Destroy EGL OpenGL window." from C
    with physics.silence_stdout():
        for client in _CLIENTS.values():
            if client >= 0:
                physics.disconnect(client)
    _CLIENTS.clear()


def renderer_client(renderer: str = "auto") -> tuple[int, str]:
    """This process's pybullet client for ``renderer`` ("auto", "egl", "tiny"), made once and
    reused; returns (client, "egl" | "tiny"). "auto" is EGL when its plugin loads."""
    if renderer not in ("auto", "egl", "tiny"):
        raise ValueError(f"unknown renderer {renderer!r}; valid: auto, egl, tiny")
    if renderer in ("auto", "egl") and "egl" not in _CLIENTS and "egl_failed" not in _CLIENTS:
        client, loaded = physics.connect(egl=True)
        if loaded:
            _CLIENTS["egl"] = client
        else:
            physics.disconnect(client)
            _CLIENTS["egl_failed"] = -1
    if renderer in ("auto", "egl") and "egl" in _CLIENTS:
        return _CLIENTS["egl"], "egl"
    if renderer == "egl":
        raise RuntimeError("the pybullet EGL renderer plugin does not load on this machine")
    if "tiny" not in _CLIENTS:
        _CLIENTS["tiny"] = physics.connect(egl=False)[0]
    return _CLIENTS["tiny"], "tiny"


def linearize_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """pybullet's non-linear depth buffer (values in [0, 1]) -> float32 metric z-depth; pixels at
    the far plane (nothing rendered) become 0."""
    b = np.asarray(buffer, dtype=np.float64)
    z = far * near / (far - (far - near) * b)
    z[b >= 1.0 - 1e-7] = 0.0
    return z.astype(np.float32)


def rasterize(
    world: RenderWorld, K: np.ndarray, cam_pose: np.ndarray, width: int, height: int,
    near: float, far: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 z-depth (m, 0 = no return) and (H, W) int32 body ids (-1 = nothing).

    TinyRenderer samples pixel (u, v) at (u + 0.5, v - 0.5) of the OpenGL convention (measured:
    a sphere's mask centroid lands half a pixel off its projected centre); its principal point is
    shifted by (-0.5, +0.5) to cancel that, so both renderers agree with ``K``."""
    if world.renderer == "tiny":
        K = np.array(K, dtype=np.float64)
        K[0, 2] -= 0.5
        K[1, 2] += 0.5
    # the EGL plugin prints its GL vendor strings from C on the first image after a reset
    with physics.silence_stdout():
        _, _, _, dep, seg = pb.getCameraImage(
            width, height, view_matrix(cam_pose), projection_matrix(K, width, height, near, far),
            renderer=pb.ER_BULLET_HARDWARE_OPENGL,
            flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=world.client,
        )
    depth = linearize_depth(np.asarray(dep).reshape(height, width), near, far)
    seg = np.asarray(seg, dtype=np.int64).reshape(height, width)
    body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1).astype(np.int32)
    return depth, body


def _pixel_rays(K: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(W,) and (H,) float32 camera-frame ray slopes x / z and y / z of the pixel centres."""
    xs = ((np.arange(width) - K[0, 2]) / K[0, 0]).astype(_F32)
    ys = ((np.arange(height) - K[1, 2]) / K[1, 1]).astype(_F32)
    return xs, ys


def ground_depth(
    K: np.ndarray, cam_pose: np.ndarray, width: int, height: int, near: float, far: float,
    half_extent: float = GROUND_HALF_EXTENT,
) -> np.ndarray:
    """(H, W) float32 exact z-depth (m) of the ground square |x|, |y| <= ``half_extent``, z = 0
    through every pixel centre; 0 where the ray misses it or the hit is outside [near, far]."""
    xs, ys = _pixel_rays(K, width, height)
    R = np.asarray(cam_pose, np.float64)[:3, :3].astype(_F32)
    o = np.asarray(cam_pose, np.float64)[:3, 3]
    dz = R[2, 0] * xs[None, :] + (R[2, 1] * ys[:, None] + R[2, 2])  # world dz per unit z-depth
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _F32(-o[2]) / np.minimum(dz, _F32(-1e-12))
    ok = (t >= near) & (t <= far)
    for a in (0, 1):
        c = t * (R[a, 0] * xs[None, :] + (R[a, 1] * ys[:, None] + R[a, 2]))
        c += _F32(o[a])
        ok &= np.abs(c) <= half_extent
    t[~ok] = 0.0
    return t


def pixel_normals(
    depth: np.ndarray, instance_mask: np.ndarray, K: np.ndarray, index: np.ndarray
) -> np.ndarray:
    """(N, 3) float32 camera-frame unit normals, facing the camera, at the N pixels of flat
    (row-major) ``index`` of a (H, W) z-depth image (all with depth > 0), estimated from the depth.

    Per pixel the tangents along u and v are the differences to the left or right (up or down)
    neighbour of the same instance, whichever has the smaller depth jump (so a silhouette or a
    self-occlusion edge does not bend the normal); the normal is their cross product. Within one
    rasterised triangle this is the exact face normal. A pixel without a usable neighbour along u
    or v gets the reversed viewing ray.
    """
    h, w = depth.shape
    xs, ys = _pixel_rays(K, w, h)
    z = np.asarray(depth, _F32).ravel()
    ids = np.asarray(instance_mask).ravel()
    index = np.asarray(index, np.int64)
    rows, cols = np.divmod(index, w)
    z0, i0 = z[index], ids[index]
    x0, y0 = xs[cols] * z0, ys[rows] * z0

    def tangent(step: int, inside_lo: np.ndarray, inside_hi: np.ndarray, along_u: bool):
        """Difference vector (3 x (N,)) to the better of the two neighbours, and validity."""
        best, ok_any = None, np.zeros(len(index), bool)
        for sign, inside in ((1, inside_hi), (-1, inside_lo)):
            j = np.where(inside, index + sign * step, index)
            zj = z[j]
            ok = inside & (zj > 0) & (ids[j] == i0)
            if along_u:
                dx = sign * (xs[np.where(inside, cols + sign, cols)] * zj - x0)
                dy = sign * (ys[rows] * zj - y0)
            else:
                dx = sign * (xs[cols] * zj - x0)
                dy = sign * (ys[np.where(inside, rows + sign, rows)] * zj - y0)
            dz = sign * (zj - z0)
            if best is None:
                best = [dx, dy, dz]
                jump = np.where(ok, np.abs(dz), np.inf)
            else:
                use = ok & (np.abs(dz) < jump)
                best = [np.where(use, b, a) for a, b in zip(best, (dx, dy, dz), strict=True)]
            ok_any |= ok
        return best, ok_any

    (ux, uy, uz), ok_u = tangent(1, cols > 0, cols < w - 1, True)
    (vx, vy, vz), ok_v = tangent(w, rows > 0, rows < h - 1, False)
    n = np.stack([uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx], axis=1)
    ray = np.stack([xs[cols], ys[rows], np.ones(len(index), _F32)], axis=1)
    bad = ~(ok_u & ok_v) | (_dot(n, n) <= 0)
    n[bad] = -ray[bad]
    n *= (-np.sign(_dot(n, ray) + _F32(1e-30)) / np.sqrt(np.maximum(_dot(n, n), _F32(1e-30)))
          )[:, None]
    return n


def depth_normals(depth: np.ndarray, instance_mask: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 camera-frame unit normals of a z-depth image (:func:`pixel_normals` at
    every pixel with depth > 0; zeros elsewhere)."""
    h, w = depth.shape
    out = np.zeros((h, w, 3), _F32)
    index = np.flatnonzero(np.asarray(depth).ravel() > 0)
    out.reshape(-1, 3)[index] = pixel_normals(depth, instance_mask, K, index)
    return out


def light_coefficients(light: SphereLight) -> dict[str, float]:
    """The Phong mapping of the sphere light (docs/frames.md): diffuse gain sqrt(E / 10000 lux)
    x 0.75 (a camera's compressive exposure response), ambient 0.12 + 0.06 r (bigger lights fill
    more), specular 0.25 x (0.5 m / r) (bigger lights spread their highlight)."""
    return {
        "diffuse": 0.75 * float(np.sqrt(light.intensity_lux / 10000.0)),
        "ambient": 0.12 + 0.06 * light.radius,
        "specular": 0.25 * 0.5 / light.radius,
        "shininess": 32.0,
    }


def _sphere_samples(n: int) -> np.ndarray:
    """(n, 3) fixed points on the unit sphere (Fibonacci); the centre when n == 1."""
    if n <= 1:
        return np.zeros((1, 3))
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    a = np.pi * (3 - np.sqrt(5)) * k
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)


class FrameRenderer:
    """Renders frames of one scene from one reused pybullet client.

    ``render(K, cam_pose, light)`` returns ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 m,
    ``instance_mask`` (H, W) uint16 (0 ground/background, 1..K) and ``semantic_mask`` (H, W)
    uint16 (category ids, 0 background), plus ``normals`` (H, W, 3) float32 world-frame unit
    normals (exact, ray cast against the true meshes; zeros where depth == 0) when
    ``with_normals``.

    ``shadow_samples``: points of the light sphere tested for soft shadows (0 = no shadows).
    ``shading``: "fast" (normals from the depth buffer, shadow rays at one pixel per 2x2 block of
    one surface) or "exact" (ray-cast mesh normals and shadow rays at every pixel; the reference
    the fast path is measured against, several times slower).
    """

    def __init__(
        self, scene, library, camera: CameraConfig, renderer: str = "auto",
        colors: Mapping[int, Sequence[float]] | None = None, shadow_samples: int = 0,
        shading: str = "fast",
    ) -> None:
        if shading not in ("fast", "exact"):
            raise ValueError(f"unknown shading {shading!r}; valid: fast, exact")
        self.camera = camera
        self.shading = shading
        self.client, self.renderer = renderer_client(renderer)
        colors = dict(colors or instance_colors(scene))
        self.world = build_render_world(self.client, scene, library, colors)
        self.world.renderer = self.renderer
        meshes = scene.instance_meshes(library)
        self._meshes = meshes
        self._raycaster: MeshRaycaster | None = None
        k = len(scene.instances)
        self._body_lut = np.zeros(max(self.world.bodies.values(), default=0) + 1, dtype=np.uint16)
        for body, inst in self.world.instance_of_body().items():
            self._body_lut[body] = inst
        self._semantic = np.zeros(k + 1, dtype=np.uint16)
        albedo = np.zeros((k + 1, 3))
        albedo[0] = GROUND_RGB
        for inst in scene.instances:
            self._semantic[inst.instance_id] = inst.category_id
            albedo[inst.instance_id] = colors.get(inst.instance_id, (0.7, 0.7, 0.7))[:3]
        self._albedo = albedo.astype(_F32)
        self.shadow_samples = int(shadow_samples)
        lo = [m.bounds[0] for m in meshes] or [np.zeros(3)]
        hi = [m.bounds[1] for m in meshes] or [np.zeros(3)]
        self._pile_bounds = (np.min(lo, axis=0) - 1e-3, np.max(hi, axis=0) + 1e-3)

    @property
    def raycaster(self) -> MeshRaycaster:
        """The scene's :class:`MeshRaycaster` (built on first use: shadows, exact normals)."""
        if self._raycaster is None:
            self._raycaster = MeshRaycaster(self._meshes)
        return self._raycaster

    def render(
        self, K: np.ndarray, cam_pose: np.ndarray, light: SphereLight, with_normals: bool = False
    ) -> dict[str, np.ndarray]:
        """One frame (keys and shapes in the class docstring) for intrinsics ``K`` (3, 3),
        T_world_camera ``cam_pose`` (4, 4) and ``light``: objects rasterised by pybullet, ground
        composited analytically, RGB shaded in numpy; independent of earlier frames."""
        cam = self.camera
        w, h = cam.width, cam.height
        depth, body = rasterize(self.world, K, cam_pose, w, h, cam.near, cam.far)
        depth[body < 0] = 0.0
        inst = self._body_lut[np.maximum(body, 0)]
        inst[depth == 0] = 0
        g = ground_depth(K, cam_pose, w, h, cam.near, cam.far)
        on_ground = (g > 0) & ((depth == 0) | (g < depth))
        depth[on_ground] = g[on_ground]
        inst[on_ground] = 0
        out = {"depth": depth, "instance_mask": inst, "semantic_mask": self._semantic[inst]}
        exact = self._exact_normals(K, cam_pose, depth, inst) if (
            with_normals or self.shading == "exact") else None
        # RGB never depends on with_normals: fast shading always uses the depth normals
        shade_with = exact if self.shading == "exact" else None
        out["rgb"] = self._shade(K, cam_pose, depth, inst, light, shade_with)
        if with_normals:
            out["normals"] = exact
        return out

    def _exact_normals(self, K, cam_pose, depth, inst) -> np.ndarray:
        """(H, W, 3) float32 world unit normals: ground (0, 0, 1); objects the face normal of the
        true mesh hit by the pixel ray, facing the camera; zeros where depth == 0."""
        h, w = depth.shape
        normals = np.zeros((h, w, 3), _F32)
        normals[(depth > 0) & (inst == 0), 2] = 1.0
        rows, cols = np.nonzero(inst > 0)
        if len(rows):
            xs, ys = _pixel_rays(K, w, h)
            d = np.stack([xs[cols], ys[rows], np.ones(len(rows), _F32)], 1) @ (
                np.asarray(cam_pose)[:3, :3].T.astype(_F32))
            hit = self.raycaster.cast(np.broadcast_to(cam_pose[:3, 3], d.shape), d)
            n = np.where(np.isfinite(hit["t"])[:, None], hit["normal"], -d)
            n *= -np.sign(np.einsum("ij,ij->i", n, d) + 1e-30)[:, None]
            normals[rows, cols] = n / np.linalg.norm(n, axis=1, keepdims=True)
        return normals

    def _shade(self, K, cam_pose, depth, inst, light: SphereLight, exact) -> np.ndarray:
        """(H, W, 3) uint8 RGB (see the module docstring), computed per pixel in the camera frame
        on (H, W) float32 planes. ``exact``: world normals to shade with ("exact" shading) or
        None (ground analytic, objects :func:`pixel_normals`)."""
        h, w = depth.shape
        R = np.asarray(cam_pose, np.float64)[:3, :3]
        o = np.asarray(cam_pose, np.float64)[:3, 3]
        xs, ys = _pixel_rays(K, w, h)
        valid = depth > 0
        z = depth
        X = xs[None, :] * z
        Y = ys[:, None] * z
        if exact is not None:
            nc = exact.reshape(-1, 3) @ R.astype(_F32)
            nx, ny, nz = (np.ascontiguousarray(nc[:, a]).reshape(h, w) for a in range(3))
        else:
            g = (R[2] if o[2] >= 0 else -R[2]).astype(_F32)  # ground normal, world +-z
            nx, ny, nz = (np.full((h, w), g[a], _F32) for a in range(3))
            obj = np.flatnonzero(inst.ravel() > 0)
            if len(obj):
                n = pixel_normals(depth, inst, K, obj)
                for plane, a in ((nx, 0), (ny, 1), (nz, 2)):
                    plane.ravel()[obj] = n[:, a]
        lc = (R.T @ (np.asarray(light.position, np.float64) - o)).astype(_F32)
        lx, ly, lz = lc[0] - X, lc[1] - Y, lc[2] - z
        inv = _F32(1.0) / np.sqrt(lx * lx + ly * ly + lz * lz)
        lx *= inv
        ly *= inv
        lz *= inv
        # unit vector to the eye: -(x/z, y/z, 1) normalised, a function of the pixel only
        iv_ = _F32(1.0) / np.sqrt(xs[None, :] ** 2 + ys[:, None] ** 2 + _F32(1.0))
        hx, hy, hz = lx - xs[None, :] * iv_, ly - ys[:, None] * iv_, lz - iv_
        lam = nx * lx + ny * ly + nz * lz
        nh = (nx * hx + ny * hy + nz * hz) / np.sqrt(hx * hx + hy * hy + hz * hz + _F32(1e-30))
        co = light_coefficients(light)
        vis = self._visibility(X, Y, z, (nx, ny, nz), inst, valid, R, o, light)
        lit = lam > 0
        np.maximum(lam, _F32(0.0), out=lam)
        np.maximum(nh, _F32(0.0), out=nh)
        spec = nh
        for _ in range(5):  # ** 32
            np.multiply(spec, spec, out=spec)
        spec *= _F32(co["specular"]) * lit
        shade = lam
        if vis is not None:
            shade *= vis
            spec *= vis
        shade *= _F32(co["diffuse"])
        shade += _F32(co["ambient"])
        bg = ~valid
        shade[bg] = co["ambient"] + 0.5 * co["diffuse"]
        spec[bg] = 0.0
        gain = light.color_rgb.astype(_F32) * _F32(255.0)
        albedo = self._albedo * gain  # (K + 1, 3) per frame: albedo x light colour x 255
        index = inst.astype(np.intp)
        rgb = np.empty((h, w, 3), np.uint8)
        for a in range(3):
            ch = albedo[:, a].copy()[index]
            ch[bg] = BACKGROUND_RGB[a] * gain[a]
            ch *= shade
            ch += spec * gain[a]
            np.clip(ch, 0.0, 255.0, out=ch)
            ch += _F32(0.5)
            rgb[..., a] = ch  # truncation of x + 0.5: round half up
        return rgb

    def _visibility(self, X, Y, z, normals, inst, valid, R, o, light: SphereLight):
        """(H, W) float32 fraction of the light's ``shadow_samples`` points visible from each
        pixel's surface point (camera-frame planes ``X``, ``Y``, ``z`` and ``normals``), or None
        without shadows.

        "fast": a pixel takes the value of its 2x2 block's top-left pixel when that one sees the
        same instance at a depth within 2 % + 2 mm; every other pixel casts its own rays.
        Rays are only cast where the segment to the light can cross the pile's bounds."""
        if self.shadow_samples <= 0 or not valid.any():
            return None
        h, w = z.shape
        if self.shading == "fast":
            rep_z = np.repeat(np.repeat(z[::2, ::2], 2, 0), 2, 1)[:h, :w]
            rep_i = np.repeat(np.repeat(inst[::2, ::2], 2, 0), 2, 1)[:h, :w]
            own = valid & ((rep_z <= 0) | (rep_i != inst)
                           | (np.abs(z - rep_z) > _F32(0.02) * z + _F32(2e-3)))
            cast = own.copy()
            cast[::2, ::2] |= valid[::2, ::2]
        else:
            own = cast = valid
        sel = np.flatnonzero(cast.ravel())
        p = np.stack([X.ravel()[sel], Y.ravel()[sel], z.ravel()[sel]], axis=1)
        n = np.stack([c.ravel()[sel] for c in normals], axis=1)
        Rt = R.T.astype(_F32)
        plane = np.ones((h, w), _F32)
        plane.ravel()[sel] = self._occlusion(
            p @ Rt + o.astype(_F32), n @ Rt, inst.ravel()[sel] > 0, light
        )
        if self.shading == "fast":
            rep = np.repeat(np.repeat(plane[::2, ::2], 2, 0), 2, 1)[:h, :w]
            plane = np.where(own, plane, rep)
        return plane

    def _occlusion(self, p, n, obj, light: SphereLight) -> np.ndarray:
        """(N,) float32 fraction of the light's sample points visible from world points ``p``.

        A segment p -> s (s within ``radius`` of the light centre c) can only be blocked where it
        passes through the pile's bounds; below the pile top its xy stays within ``radius`` of the
        segment p -> c, so points whose p -> c segment misses the bounds grown by the radius are
        lit by every sample (exact culling)."""
        lo, hi = self._pile_bounds
        c = light.position.astype(_F32)
        frac = np.clip((hi[2] - p[:, 2]) / np.maximum(c[2] - p[:, 2], 1e-6), 0.0, 1.0)
        qx = p[:, 0] + (c[0] - p[:, 0]) * frac
        qy = p[:, 1] + (c[1] - p[:, 1]) * frac
        r = light.radius
        test = (
            (np.maximum(p[:, 0], qx) >= lo[0] - r) & (np.minimum(p[:, 0], qx) <= hi[0] + r)
            & (np.maximum(p[:, 1], qy) >= lo[1] - r) & (np.minimum(p[:, 1], qy) <= hi[1] + r)
        )
        test |= obj
        vis = np.ones(len(p), dtype=_F32)
        if not test.any() or not self._meshes:
            return vis
        start = p[test] + _F32(SHADOW_BIAS) * n[test]
        free = np.zeros(len(start), dtype=_F32)
        samples = light.position + light.radius * _sphere_samples(self.shadow_samples)
        for s in samples:
            free += ~self.raycaster.occluded(start, s - start, 1.0)
        vis[test] = free / _F32(len(samples))
        return vis


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.sqrt(np.maximum(_dot(v, v), _F32(1e-30)))[:, None]
