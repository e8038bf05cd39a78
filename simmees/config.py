"""Dataclass configs for every pipeline stage, with the paper's values as defaults.

Two named presets: ``paper`` (the Sim-MEES paper's settings) and ``demo`` (a few small scenes
that run in minutes on a laptop). Configs round-trip through TOML or YAML files::

    cfg = get_preset("demo")
    save_config(cfg, "my.toml")
    cfg2 = load_config("my.toml")   # == cfg

All lengths are metres, masses kilograms, times seconds, angles radians (docs/conventions.md).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import sys
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "SceneConfig",
    "CameraConfig",
    "ViewpointConfig",
    "LightConfig",
    "FrameConfig",
    "CandidateConfig",
    "CollisionConfig",
    "SealConfig",
    "DynamicsConfig",
    "Config",
    "PRESETS",
    "ConfigError",
    "get_preset",
    "load_config",
    "save_config",
    "config_from_dict",
    "config_from_manifest",
    "config_to_dict",
    "config_hash",
    "validate_config",
]


class ConfigError(ValueError):
    """A config file or dict that cannot be turned into a :class:`Config`."""


@dataclass
class SceneConfig:
    """Cluttered-scene drop and settle (paper §III-A)."""

    min_objects: int = 1
    max_objects: int = 20
    scale_range: tuple[float, float] = (1.0, 1.5)
    friction_range: tuple[float, float] = (0.0, 1.0)
    drop_xy_range: tuple[float, float] = (-0.1, 0.1)
    drop_z_range: tuple[float, float] = (0.5, 0.8)
    #: simulated time between two drops (the paper's 0.5 s "rendering time step")
    drop_interval: float = 0.5
    time_step: float = 1.0 / 240.0
    solver_iterations: int = 50
    #: an object is at rest when |v| and |w| stay below these for ``rest_duration`` seconds
    rest_linear_velocity: float = 0.01
    rest_angular_velocity: float = 0.1
    rest_duration: float = 0.25
    #: give up settling after this much simulated time (objects still moving are removed)
    settle_timeout: float = 10.0
    #: objects whose centre leaves |x|, |y| <= this are removed (the authors' 40 cm)
    workspace_half_extent: float = 0.4
    #: rolling and spinning resistance (metres: torque = this x normal force), so round objects
    #: stop rolling as on a real floor instead of leaving the workspace
    rolling_friction: float = 0.002
    #: Bullet multiplies the two frictions of a contact: mu = 1 on the ground keeps object-ground
    #: contacts at the object's own sampled mu
    ground_friction: float = 1.0
    #: object masses (docs/objects.md "Masses"): "calibrated" (per-category effective densities
    #: from real household objects, the default), "solid" (material density: every mesh solid)
    #: or "authors" (``authors_density`` for every object, as the authors' released code)
    mass_model: str = "calibrated"
    #: kg/m^3 for ``mass_model = "authors"``: their code used 100 (suction runs), 50 (grasp runs)
    authors_density: float = 100.0



@dataclass
class CameraConfig:
    """Intrinsics: jittered around a PrimeSense Carmine 1.09 (640x480, 57.5 x 45 deg FOV)."""

    width: int = 640
    height: int = 480
    fov_x_deg: float = 57.5
    fov_y_deg: float = 45.0
    #: relative std-dev of the focal lengths, absolute std-dev of the principal point (pixels)
    focal_jitter: float = 0.01
    principal_jitter_px: float = 2.0
    near: float = 0.05
    far: float = 20.0


@dataclass
class ViewpointConfig:
    """Camera positions uniform in spherical coordinates, looking at the scene centre."""

    rho_range: tuple[float, float] = (0.5, 10.0)
    phi_range: tuple[float, float] = (0.0, math.pi / 2)
    theta_range: tuple[float, float] = (0.0, math.pi)


@dataclass
class LightConfig:
    """A randomised sphere light (paper §III-B)."""

    position_xy_range: tuple[float, float] = (-4.5, 4.5)
    position_z_range: tuple[float, float] = (3.0, 8.0)
    radius_range: tuple[float, float] = (0.5, 2.0)
    intensity_range: tuple[float, float] = (3000.0, 20000.0)
    #: common warehouse light colours (name -> colour temperature in kelvin)
    colors: dict[str, float] = field(
        default_factory=lambda: {
            "high_pressure_sodium": 2100.0,
            "warm_white_led": 3000.0,
            "metal_halide": 4200.0,
            "neutral_white_led": 4000.0,
            "cool_white_fluorescent": 4100.0,
            "daylight_led": 5000.0,
            "cool_daylight_led": 6500.0,
        }
    )


@dataclass
class FrameConfig:
    """Frames rendered per scene and the fused overview cloud used for candidate sampling."""

    frames_per_scene: int = 800
    camera: CameraConfig = field(default_factory=CameraConfig)
    viewpoint: ViewpointConfig = field(default_factory=ViewpointConfig)
    light: LightConfig = field(default_factory=LightConfig)
    #: "auto" (EGL when it loads, else TinyRenderer), "egl" or "tiny"
    renderer: str = "auto"
    #: fixed overview cameras fused into the per-scene object cloud (the authors fuse 5 views)
    fused_views: int = 5
    fused_view_distance: float = 0.8
    fused_voxel_size: float = 0.002
    #: also store ``frames/depth_sensor``: the depth as the Carmine 1.09 would see it
    #: (:mod:`simmees.datasets.sensor`, default parameters; docs/frames.md)
    sensor_depth: bool = False


@dataclass
class CandidateConfig:
    """Farthest-point sampling + Darboux frames (paper §III-C.1, authors' code)."""

    suction_points_per_object: int = 100
    grasp_points_per_object: int = 300
    #: neighbourhood radius for the Darboux frame (sum of n n^T)
    darboux_radius: float = 0.015
    #: in-plane rotations about the approach axis per point, each uniform in [0, 2 pi) (the
    #: paper's "uniformly between 0 and 2 pi"), jointly spread over one symmetry period
    grasp_rotations: int = 12
    #: the parallel jaws' rotational symmetry about the approach axis: they look the same
    #: after a turn of 2 pi / n, so a point's rotations are spread evenly over [0, 2 pi / n)
    #: (one random offset per point) and each gets a random multiple of 2 pi / n on top; with
    #: 2 (the built-in jaws) every rotation of a point is a distinct grasp. 1 spreads them over
    #: the full turn, as versions before it did: with an even count, rotations k and
    #: k + count / 2 are then one grasp twice (the same verdicts, measured)
    grasp_rotation_symmetry: int = 2
    #: standoffs per rotation, stratified-uniform in ``grasp_standoff_range``
    grasp_standoffs: int = 4
    #: the standoffs' range as fractions of the gripper's finger depth: (0, 1) = [0, d], the
    #: paper's "uniformly ... from 0 to d"; the authors' code samples 1-7 cm for the Fetch's
    #: 6 cm fingers, (1/6, 7/6) (``simmees ablation --authors-standoffs``). Above 1 the palm reaches
    #: past the sampled point, which only a rim or an edge lets through the collision check
    grasp_standoff_range: tuple[float, float] = (0.0, 1.0)


@dataclass
class CollisionConfig:
    """Parallel-jaw analytic checks."""

    #: the target must put at least this many surface samples inside the closing volume
    min_points_between_fingers: int = 10
    #: what the closing-region check asks: "pads" (``min_points_between_fingers`` target
    #: surface samples in the box the pads sweep) or "mid_cube" (the authors' code: a cube of
    #: ``mid_cube_size`` on the closing axis, half the finger depth behind the fingertips,
    #: must meet an object: a target sample inside it, or its centre inside an object)
    closing_check: str = "pads"
    #: edge of the "mid_cube" check's cube (m; the authors' 1 cm)
    mid_cube_size: float = 0.01
    #: collision tolerance (metres): contacts shallower than this are not collisions
    tolerance: float = 0.0005


@dataclass
class SealConfig:
    """Spider-web suction seal model (paper §III-D.2) and the Dex-Net 3.0 baseline."""

    rings: int = 15
    vertices_per_ring: int = 64
    #: springs may change length by at most this fraction
    max_spring_strain: float = 0.10
    dexnet_vertices: int = 8
    #: Dex-Net cone apex height above the lip, as a fraction of the cup radius
    dexnet_apex_height_ratio: float = 1.0
    #: rays start this far above the contact plane
    ray_start_offset: float = 0.05
    #: approach path checked for collisions this far back along the normal
    approach_clearance: float = 0.10
    #: the cup's approach check: "swept" (the cup and its shaft swept ``approach_clearance``
    #: back along the normal must touch nothing) or "ring_rays" (the authors' code:
    #: ``vertices_per_ring`` rays along the normal from the lip ring, ``approach_clearance``
    #: long, must hit nothing; the shaft and the wider bellows are not checked)
    approach_check: str = "swept"


@dataclass
class DynamicsConfig:
    """Dynamics trials in the whole cluttered scene (paper §III-C.2, §III-D.2)."""

    time_step: float = 1.0 / 240.0
    solver_iterations: int = 50
    pregrasp_distance: float = 0.10
    lift_height: float = 0.20
    shake: bool = True
    #: suction success: the object rose at least this much and is still attached
    min_lift: float = 0.10
    #: "clutter" (whole pile dynamic, the paper's method) or "single" (ablation)
    mode: str = "clutter"
    #: force limit (N; N m on the angular rows) of the floating-wrist constraint (a UR10's 10 kg)
    arm_force: float = 100.0
    #: wrist speed on the approach (m/s)
    approach_speed: float = 0.25
    #: suction: the cup may travel this far (m) past the candidate contact point seeking contact
    approach_overshoot: float = 0.015
    #: minimum-jerk lift duration (s)
    lift_duration: float = 0.8
    #: parallel-jaw shake: duration (s), frequency (Hz), translation (m), rotation (rad)
    shake_duration: float = 1.0
    shake_frequency: float = 2.0
    shake_translation: float = 0.02
    shake_rotation: float = 0.25
    #: suction: sideways move after the lift (m, along world x) and its duration (s)
    move_distance: float = 0.10
    move_duration: float = 0.6
    #: rest at the end of a script before judging (s)
    hold_duration: float = 0.1
    #: simulated settle (s) of the rebuilt pile, gripper parked, before the trial start state is
    #: saved (every trial of a call starts from that state)
    warmup_duration: float = 0.25
    #: fast path: freeze objects that cannot take part and stop early (False: full fidelity)
    fast: bool = True
    #: fast path: objects within this distance (m) of the gripper's (and the carried
    #: target's) swept volume stay dynamic
    freeze_margin: float = 0.01
    #: fast path: the target's contacts (and theirs, up to this depth) stay dynamic
    contact_depth: int = 1
    #: fast path: objects resting on a dynamic one stay dynamic (transitively) when within this
    #: distance (m) of the target's AABB; the target's own loads always (negative: no limit)
    closure_radius: float = 0.10
    #: fast path: the closure's objects (those resting on a dynamic neighbour, but not on the
    #: target) start frozen and are made dynamic once a support moves more than this (m)
    #: (negative, the default: dynamic from the start; experimental, see docs/dynamics.md)
    lazy_closure: float = -1.0
    #: fast path: an object that moved more than this (m) during the warm-up is never frozen
    unsettled_distance: float = 0.002
    #: fast path: the approach skips the free space in front of the gripper, starting this far
    #: (m) from the nearest body
    approach_clearance: float = 0.01
    #: fast path: drop and freeze checks every this many steps during lift / shake / move
    check_interval: int = 4
    #: fast path: a lifted parallel-jaw target touched by neither finger for this many steps
    #: (counted at the checks) is ``dropped``
    drop_steps: int = 12
    #: fast path: parallel jaws closed to within this (m) of min_width with a finger off the
    #: target hold nothing: the closing stops there and the trial ends as ``empty`` (negative:
    #: off; jaws shut on a target both fingers touch close on as in full fidelity)
    closed_gap: float = 0.001
    #: fast path: the closing jaws count as stalled when their opening stops changing (the
    #: fingers may still move together, sliding the object); False: when both fingers stop
    stall_on_width: bool = True
    #: fast path: end a parallel-jaw trial as ``empty`` before closing when the closing
    #: fingers cannot come near the resting target
    miss_check: bool = True
    #: fast path: after the clearance skip, also skip the part of the approach path that
    #: stays clear of every body (probed along the path), up to approach_clearance before
    #: the path first comes near one
    path_skip: bool = True
    #: fast path: repeat the miss check every check_interval steps while the jaws close
    miss_recheck: bool = True
    #: fast path: once the gripper and the lifted target are above an object (with everything
    #: the rest of the planned motion can lower them, + freeze_margin), freeze that object
    freeze_lifted: bool = True
    #: fast path, with freeze_lifted: also freeze objects at rest beside (in x / y) the region
    #: the rest of the motion can sweep (experimental)
    lifted_lateral: bool = False
    #: fast path: constraint-solver iterations per step on the approach (parallel jaws: until
    #: the fingers start closing; suction: until the cup attaches), 0: solver_iterations. The
    #: warm-up that makes the start state, and everything after the grasp, use solver_iterations
    fast_approach_iterations: int = 0
    #: fast path, parallel jaws: solver iterations per step while the fingers close (until the
    #: target is released into the grip), 0: solver_iterations
    fast_closing_iterations: int = 0
    #: fast path, after the warm-up: the solver stops iterating on a step once its residual
    #: (sum of squared impulse changes of one iteration, (N s)^2) falls below this (pybullet's
    #: ``solverResidualThreshold``; negative: pybullet's default, 1e-7)
    fast_residual_threshold: float = -1.0
    #: fast path, after the warm-up: contact points with a separation above this (m) are kept
    #: in the manifolds but not given to the solver (every body's
    #: ``contactProcessingThreshold``; negative: all of them, Bullet's default)
    fast_contact_processing: float = -1.0
    #: fast path: also freeze, mid-trial, objects left clear of the lifted target (experimental:
    #: makes results depend on the order of candidates; see docs/dynamics.md)
    freeze_when_clear: bool = False
    #: parallel-jaw trial: "lift" (close, lift the gripper, shake; ours) or "floor_drop" (close,
    #: hold the gripper still, lower the ground: the authors' released code;
    #: :mod:`simmees.generation.dynamics.floor_drop`)
    jaw_trial: str = "lift"
    #: floor drop: how far (m) and over how long (s) the ground is lowered; success when the
    #: target fell at most ``floor_fall_limit`` (m) (the authors: ~20 cm over 1 s, 10 cm)
    floor_drop_distance: float = 0.20
    floor_drop_duration: float = 1.0
    floor_fall_limit: float = 0.10
    #: parallel-jaw trials scale every object's mass (and inertia) by this: a uniform-density
    #: pile settled with the suction density gets the grasp density (the authors: 50 / 100)
    jaw_mass_scale: float = 1.0
    #: parallel-jaw trials: constraint-solver iterations per step (0: ``solver_iterations``).
    #: Bullet's solver needs more than 50 to hold a light target between fingers driven with
    #: 60 N: below that the fingers close through thin or light parts (docs/reproduction.md,
    #: "Why the faithful jaw trials fail")
    jaw_solver_iterations: int = 0
    #: parallel-jaw trials on a target lighter than ``jaw_light_mass`` (kg, as simulated, after
    #: ``jaw_mass_scale``) run with at least ``jaw_light_iterations`` solver iterations per step
    #: (0: off). At 50 iterations Bullet's solver lets the fingers close through a target much
    #: lighter than themselves (Fetch: <= 20 g, Robotiq 2F-140: <= 50 g, 2-10 mm plates), so the
    #: trial labels a holdable grasp a failure; 300 stop them on its faces (docs/dynamics.md,
    #: "Light targets")
    jaw_light_mass: float = 0.25
    jaw_light_iterations: int = 300
    #: parallel-jaw trials: how a finger's and the target's Coulomb mu combine. "product"
    #: (Bullet's rule): ``finger_friction`` x the target's mu; "average" (PhysX's default
    #: rule): (``finger_friction`` + the target's mu) / 2. Contacts of the fingers with other
    #: objects and every object-object contact keep Bullet's product
    jaw_friction_combine: str = "product"
    #: parallel-jaw trials: the fingers' (and palm's) Coulomb mu
    finger_friction: float = 1.0


@dataclass
class Config:
    """Everything one generation run needs; the hash of this fixes a dataset."""

    seed: int = 0
    num_scenes: int = 500
    end_effectors: list[str] = field(
        default_factory=lambda: ["fetch", "robotiq_2f140", "suction_15mm", "suction_25mm"]
    )
    #: user end effectors by name: the content of the spec files named in ``end_effectors``
    #: (filled in by the run's validation, so the manifest can rebuild them at evaluation time)
    end_effector_specs: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: "builtin" or a folder of meshes (see ObjectLibrary.from_folder)
    library: str = "builtin"
    scene: SceneConfig = field(default_factory=SceneConfig)
    frames: FrameConfig = field(default_factory=FrameConfig)
    candidates: CandidateConfig = field(default_factory=CandidateConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    seal: SealConfig = field(default_factory=SealConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    ablations: bool = False
    #: candidates per chunk of the analytic checks and of the dynamics trials: bounds a
    #: worker's working memory whatever the scene size (frames stream into the scene file one
    #: at a time; docs/scale.md). Results do not depend on it, so it is not in the config hash.
    chunk_size: int = 4096


#: settings that change how a dataset is computed but never what it holds: left out of
#: :func:`config_hash`, so a dataset can be resumed with another value
HASH_NEUTRAL = ("chunk_size",)


#: the allowed values of every setting, by dotted name (every field of every dataclass above
#: has one; a test checks). Rule words: ``int>=N`` an integer >= N; ``>0`` / ``>=0`` a finite
#: number in that range; ``finite`` any finite number; ``(a,b)`` a finite number strictly
#: between a and b; ``range`` + a bound: a (low, high) pair with low <= high, both within the
#: bound; ``bool``; ``enum:a|b``; others are checked by name in :func:`validate_config`.
RULES: dict[str, str] = {
    "seed": "int>=0", "num_scenes": "int>=1", "end_effectors": "end_effectors",
    "library": "nonempty", "ablations": "bool", "end_effector_specs": "specs",
    "chunk_size": "int>=1",
    "scene.min_objects": "int>=1", "scene.max_objects": "int>=1",
    "scene.scale_range": "range>0", "scene.friction_range": "range>=0",
    "scene.drop_xy_range": "range", "scene.drop_z_range": "range>=0",
    "scene.drop_interval": ">=0", "scene.time_step": ">0", "scene.solver_iterations": "int>=1",
    "scene.rest_linear_velocity": ">0", "scene.rest_angular_velocity": ">0",
    "scene.rest_duration": ">=0", "scene.settle_timeout": ">0",
    "scene.workspace_half_extent": ">0", "scene.rolling_friction": ">=0",
    "scene.ground_friction": ">=0",
    "scene.mass_model": "enum:calibrated|solid|authors", "scene.authors_density": ">0",
    "frames.frames_per_scene": "int>=0", "frames.sensor_depth": "bool",
    "frames.renderer": "enum:auto|egl|tiny",
    "frames.fused_views": "int>=1", "frames.fused_view_distance": ">0",
    "frames.fused_voxel_size": ">0",
    "frames.camera.width": "int>=1", "frames.camera.height": "int>=1",
    "frames.camera.fov_x_deg": "(0,180)", "frames.camera.fov_y_deg": "(0,180)",
    "frames.camera.focal_jitter": ">=0", "frames.camera.principal_jitter_px": ">=0",
    "frames.camera.near": ">0", "frames.camera.far": ">0",
    "frames.viewpoint.rho_range": "range>0", "frames.viewpoint.phi_range": "range",
    "frames.viewpoint.theta_range": "range",
    "frames.light.position_xy_range": "range", "frames.light.position_z_range": "range",
    "frames.light.radius_range": "range>0", "frames.light.intensity_range": "range>=0",
    "frames.light.colors": "colors",
    "candidates.suction_points_per_object": "int>=0",
    "candidates.grasp_points_per_object": "int>=0", "candidates.darboux_radius": ">0",
    "candidates.grasp_rotations": "int>=1", "candidates.grasp_standoffs": "int>=1",
    "candidates.grasp_rotation_symmetry": "int>=1", "candidates.grasp_standoff_range": "range>=0",
    "collision.min_points_between_fingers": "int>=0", "collision.tolerance": ">=0",
    "collision.closing_check": "enum:pads|mid_cube", "collision.mid_cube_size": ">0",
    "seal.rings": "int>=1", "seal.vertices_per_ring": "int>=3", "seal.max_spring_strain": ">0",
    "seal.dexnet_vertices": "int>=3", "seal.dexnet_apex_height_ratio": ">0",
    "seal.ray_start_offset": ">0", "seal.approach_clearance": ">=0",
    "seal.approach_check": "enum:swept|ring_rays",
    "dynamics.time_step": ">0", "dynamics.solver_iterations": "int>=1",
    "dynamics.pregrasp_distance": ">=0", "dynamics.lift_height": ">0", "dynamics.shake": "bool",
    "dynamics.min_lift": ">=0", "dynamics.mode": "enum:clutter|single",
    "dynamics.lazy_closure": "finite", "dynamics.path_skip": "bool",
    "dynamics.miss_recheck": "bool", "dynamics.freeze_lifted": "bool",
    "dynamics.lifted_lateral": "bool", "dynamics.fast_approach_iterations": "int>=0",
    "dynamics.fast_closing_iterations": "int>=0",
    "dynamics.fast_residual_threshold": "finite", "dynamics.fast_contact_processing": "finite",
    "dynamics.arm_force": ">0", "dynamics.approach_speed": ">0",
    "dynamics.approach_overshoot": ">=0", "dynamics.lift_duration": ">0",
    "dynamics.shake_duration": ">=0", "dynamics.shake_frequency": ">=0",
    "dynamics.shake_translation": ">=0", "dynamics.shake_rotation": ">=0",
    "dynamics.move_distance": "finite", "dynamics.move_duration": ">0",
    "dynamics.hold_duration": ">=0", "dynamics.warmup_duration": ">=0", "dynamics.fast": "bool",
    "dynamics.freeze_margin": ">=0", "dynamics.contact_depth": "int>=0",
    "dynamics.closure_radius": "finite", "dynamics.unsettled_distance": ">=0",
    "dynamics.approach_clearance": ">=0", "dynamics.check_interval": "int>=1",
    "dynamics.drop_steps": "int>=1", "dynamics.closed_gap": "finite",
    "dynamics.stall_on_width": "bool", "dynamics.miss_check": "bool",
    "dynamics.freeze_when_clear": "bool", "dynamics.jaw_trial": "enum:lift|floor_drop",
    "dynamics.floor_drop_distance": ">0", "dynamics.floor_drop_duration": ">0",
    "dynamics.floor_fall_limit": ">=0", "dynamics.jaw_mass_scale": ">0",
    "dynamics.jaw_solver_iterations": "int>=0",
    "dynamics.jaw_light_mass": ">=0", "dynamics.jaw_light_iterations": "int>=0",
    "dynamics.jaw_friction_combine": "enum:product|average", "dynamics.finger_friction": ">=0",
}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number_problem(v: Any, bound: str) -> str | None:
    """Why ``v`` breaks ``bound`` ("" any finite, ">0", ">=0", "(a,b)"), or None."""
    if not _is_number(v):
        return f"expected a number, got {v!r}"
    if not math.isfinite(v):
        return f"must be finite, got {v!r}"
    if bound == ">0" and not v > 0:
        return f"must be > 0, got {v!r}"
    if bound == ">=0" and not v >= 0:
        return f"must be >= 0, got {v!r}"
    if bound.startswith("("):
        lo, hi = (float(x) for x in bound[1:-1].split(","))
        if not lo < v < hi:
            return f"must be between {lo:g} and {hi:g} (exclusive), got {v!r}"
    return None


def _rule_problem(value: Any, rule: str, end_effectors: Sequence[str] | None) -> str | None:
    """Why ``value`` breaks ``rule`` (see :data:`RULES`), or None."""
    if rule.startswith("int>="):
        if not isinstance(value, int) or isinstance(value, bool):
            return f"expected an integer, got {value!r}"
        low = int(rule[5:])
        return None if value >= low else f"must be >= {low}, got {value}"
    if rule == "bool":
        return None if isinstance(value, bool) else f"expected true or false, got {value!r}"
    if rule.startswith("enum:"):
        valid = rule[5:].split("|")
        return None if value in valid else f"unknown value {value!r}; valid: {', '.join(valid)}"
    if rule == "nonempty":
        return None if isinstance(value, str) and value else f"must be a non-empty string, " \
            f"got {value!r}"
    if rule.startswith("range"):
        if not isinstance(value, (tuple, list)) or len(value) != 2:
            return f"expected a (low, high) pair, got {value!r}"
        for end, v in zip(("low", "high"), value, strict=True):
            why = _number_problem(v, rule[5:])
            if why:
                return f"{end} {why}"
        return None if value[0] <= value[1] else f"low {value[0]!r} > high {value[1]!r}"
    if rule == "colors":
        if not isinstance(value, dict) or not value:
            return f"expected a non-empty table of name = kelvin, got {value!r}"
        for name, kelvin in value.items():
            why = _number_problem(kelvin, ">0")
            if why:
                return f"{name}: {why}"
        return None
    if rule == "specs":  # name -> spec record, read from spec files (docs/end_effectors.md)
        if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
            return f"expected a table of end-effector name = spec, got {value!r}"
        return None
    if rule == "end_effectors":
        if not isinstance(value, (list, tuple)) or not value:
            return "no end effectors selected" + (
                f"; valid names: {', '.join(end_effectors)}" if end_effectors else "")
        if len(set(value)) != len(value):
            return f"end effectors listed twice: {', '.join(map(str, value))}"
        bad = [e for e in value if end_effectors is not None and e not in end_effectors]
        if bad:
            return (f"unknown end effector(s) {', '.join(map(repr, bad))}; valid names: "
                    f"{', '.join(end_effectors or ())}")
        return None
    return _number_problem(value, rule if rule != "finite" else "")


def validate_config(cfg: Config, end_effectors: Sequence[str] | None = None) -> None:
    """Check every setting of ``cfg`` against :data:`RULES` and the cross-field rules
    (``scene.min_objects <= scene.max_objects``, ``frames.camera.near < far``); raise one
    :class:`ConfigError` naming each bad setting (``scene.scale_range: low 1.5 > high 1.0``).
    ``end_effectors``: the valid end-effector names (default: names are not checked)."""
    problems = []

    def walk(obj: Any, prefix: str) -> None:
        for f in dataclasses.fields(obj):
            name = f"{prefix}{f.name}"
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, f"{name}.")
                continue
            why = _rule_problem(value, RULES[name], end_effectors)
            if why:
                problems.append(f"{name}: {why}")

    walk(cfg, "")
    sc, cam = cfg.scene, cfg.frames.camera
    if not problems and sc.min_objects > sc.max_objects:
        problems.append(f"scene.min_objects: {sc.min_objects} > scene.max_objects "
                        f"{sc.max_objects}")
    if not problems and cam.near >= cam.far:
        problems.append(f"frames.camera.near: {cam.near} >= frames.camera.far {cam.far}")
    if problems:
        raise ConfigError("bad config: " + "; ".join(problems))


def _paper() -> Config:
    return Config()


def _demo() -> Config:
    # sized for `simmees demo` (all four end effectors, ablations on) to finish in a few
    # minutes on 2 cores: dynamics trials (~0.4 s each) dominate, so few candidates per object
    cfg = Config(num_scenes=4)
    # 6-10 objects per pile: with fewer the ablation rows equalled the method's (1-6: 7 objects
    # in the 4 scenes, most rows; 4-8: 17 objects, the 2.5 cm cup's single-object row)
    cfg.scene.min_objects = 6
    cfg.scene.max_objects = 10
    # 2 frames per scene: the leaderboard re-simulates 50 rows per frame and end effector for
    # each of its 4 methods, which is most of the demo's time (4 frames: 9 min on 2 cores)
    cfg.frames.frames_per_scene = 2
    # The paper's rho goes to 10 m, where a 640x480 frame sees the pile as a few pixels; the
    # demo keeps the camera within 1.5 m so its few frames show usable point clouds.
    cfg.frames.viewpoint.rho_range = (0.5, 1.5)
    cfg.candidates.suction_points_per_object = 20
    cfg.candidates.grasp_points_per_object = 6
    cfg.candidates.grasp_rotations = 4
    cfg.candidates.grasp_standoffs = 2
    return cfg


PRESETS: dict[str, typing.Callable[[], Config]] = {"paper": _paper, "demo": _demo}


def get_preset(name: str) -> Config:
    """A fresh copy of a named preset (``paper`` or ``demo``)."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(
            f"unknown preset {name!r}; valid presets: {', '.join(sorted(PRESETS))}"
        ) from None


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Plain nested dict (tuples become lists), suitable for TOML/YAML/JSON."""

    def convert(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: convert(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (list, tuple)):
            return [convert(v) for v in value]
        if isinstance(value, dict):
            return {str(k): convert(v) for k, v in value.items()}
        return value

    return convert(cfg)


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table of settings, got {value!r}")
        return _from_dict(annotation, value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {value!r}")
        return tuple(_coerce(v, a, where) for v, a in zip(value, args, strict=True))
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        return [_coerce(v, args[0], where) for v in value]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return {str(k): _coerce(v, args[1], where) for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if annotation is int or annotation is bool or annotation is str:
        if annotation is int and isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, annotation) or (annotation is int and isinstance(value, bool)):
            raise ConfigError(f"{where}: expected {annotation.__name__}, got {value!r}")
        return value
    return value


def _from_dict(cls: type, data: dict[str, Any], where: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(
            f"{where or 'config'}: unknown setting(s) {', '.join(unknown)}; "
            f"valid settings: {', '.join(names)}"
        )
    obj = cls()
    for name, value in data.items():
        setattr(obj, name, _coerce(value, hints[name], f"{where}.{name}" if where else name))
    return obj


def config_from_dict(data: dict[str, Any], base: Config | None = None) -> Config:
    """Build a :class:`Config` from a (partial) nested dict, over ``base`` (default: paper).

    Keys missing from ``data`` keep the base's values; unknown keys raise :class:`ConfigError`.
    """
    merged = config_to_dict(base if base is not None else Config())

    def merge(dst: dict[str, Any], src: dict[str, Any]) -> None:
        for key, value in src.items():
            if isinstance(value, dict) and isinstance(dst.get(key), dict) and key != "colors":
                merge(dst[key], value)
            else:
                dst[key] = copy.deepcopy(value)

    if not isinstance(data, dict):
        raise ConfigError(f"a config must be a table of settings, got {type(data).__name__}")
    merge(merged, data)
    return _from_dict(Config, merged, "")


def config_from_manifest(data: dict[str, Any]) -> Config:
    """The :class:`Config` a dataset was made with, from its manifest's ``config`` table.

    Unlike :func:`config_from_dict` (user files: a missing key takes today's default), a
    candidate, collision or dynamics setting missing from a manifest was written by a version
    before the setting existed, so it takes the value that reproduces that version's data
    (:data:`_LATER`): the judge re-simulates an older dataset as it was made."""
    data = copy.deepcopy(data)
    for section, later in _LATER.items():
        table = data.get(section)
        if isinstance(table, dict):
            for name, before in later.items():
                table.setdefault(name, before)
    return config_from_dict(data)


def load_config(path: str | Path, base: Config | None = None) -> Config:
    """Read a ``.toml``, ``.yaml``/``.yml`` or ``.json`` config file.

    A file may hold only the settings it changes; a top-level ``preset = "demo"`` picks the base.
    """
    path = Path(path)
    if path.suffix not in (".toml", ".yaml", ".yml", ".json"):
        raise ConfigError(f"{path}: unknown config format; use .toml, .yaml, .yml or .json")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror or exc}") from exc
    try:
        if path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text) or {}
        else:
            data = json.loads(text)
    except Exception as exc:  # parser errors differ per format
        raise ConfigError(f"{path} is not valid {path.suffix[1:].upper()}: {exc}") from exc
    if isinstance(data, dict) and "preset" in data:
        base = get_preset(str(data.pop("preset")))
    try:
        cfg = config_from_dict(data, base)
        validate_config(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    cfg.end_effectors = [_beside(path, e) for e in cfg.end_effectors]
    return cfg


def _beside(config_path: Path, entry: str) -> str:
    """An ``end_effectors`` entry that is a relative spec-file path, made relative to the config
    file's folder when the file is there (names pass unchanged)."""
    p = Path(entry)
    if p.suffix.lower() not in (".toml", ".yaml", ".yml", ".json") or p.is_absolute():
        return entry
    beside = config_path.parent / p
    return str(beside) if beside.exists() else entry


def save_config(cfg: Config, path: str | Path) -> None:
    """Write ``cfg`` as TOML or YAML (by suffix); :func:`load_config` reads it back equal."""
    path = Path(path)
    data = config_to_dict(cfg)
    if path.suffix == ".toml":
        import tomli_w

        path.write_text(tomli_w.dumps(data))
    elif path.suffix in (".yaml", ".yml"):
        import yaml

        path.write_text(yaml.safe_dump(data, sort_keys=False))
    elif path.suffix == ".json":
        path.write_text(json.dumps(data, indent=2))
    else:
        raise ConfigError(f"{path}: unknown config format; use .toml, .yaml, .yml or .json")


#: DynamicsConfig fields added after datasets were hashed, with their defaults
_LATER_DYNAMICS = {"jaw_trial": "lift", "floor_drop_distance": 0.20, "floor_drop_duration": 1.0,
                   "floor_fall_limit": 0.10, "jaw_mass_scale": 1.0,
                   # fast-path solver options, off by default (docs/dynamics.md)
                   "fast_approach_iterations": 0, "fast_closing_iterations": 0,
                   "fast_residual_threshold": -1.0, "fast_contact_processing": -1.0,
                   # the parallel-jaw solver iterations and friction rule (docs/reproduction.md)
                   "jaw_solver_iterations": 0, "jaw_friction_combine": "product",
                   "finger_friction": 1.0,
                   # the light-target solver iterations: a dataset made before them had none,
                   # so the default (300) hashes differently (its jaw labels differ)
                   "jaw_light_mass": 0.25, "jaw_light_iterations": 0}
#: CandidateConfig fields added after datasets were hashed, with the value that reproduces the
#: candidates of the versions before them
_LATER_CANDIDATES = {"grasp_rotation_symmetry": 1, "grasp_standoff_range": [0.0, 1.0]}
#: CollisionConfig fields added after datasets were hashed (at these values: the check before)
_LATER_COLLISION = {"closing_check": "pads", "mid_cube_size": 0.01}
#: SealConfig fields added after datasets were hashed (at this value: the check before)
_LATER_SEAL = {"approach_check": "swept"}
#: config section -> its later fields (:func:`config_hash`, :func:`config_from_manifest`)
_LATER = {"candidates": _LATER_CANDIDATES, "collision": _LATER_COLLISION,
          "seal": _LATER_SEAL, "dynamics": _LATER_DYNAMICS}


def config_hash(cfg: Config) -> str:
    """Stable sha256 (hex, 16 chars) of the config's canonical JSON (:data:`HASH_NEUTRAL`
    settings left out)."""
    data = config_to_dict(cfg)
    if not data.get("end_effector_specs"):  # configs without user end effectors keep their hash
        data.pop("end_effector_specs", None)
    for key in HASH_NEUTRAL:  # how a dataset is computed, not what it holds
        data.pop(key, None)
    # settings that came later leave the hash as it was at the value that reproduces the
    # versions before them
    for section, later in _LATER.items():
        for name, before in later.items():
            if data[section].get(name) == before:
                data[section].pop(name)
    blob = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
