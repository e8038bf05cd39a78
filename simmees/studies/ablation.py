"""The paper's ablation study (its Table II) on our own data, with false positives made visible.

``run_ablation(out, scenes)`` (``simmees ablation --out DIR --scenes N``):

1. generates ``DIR/data`` with the method's stages and the ablation stages on the same candidates
   (:func:`ablation_config`: Fetch gripper and 1.5 cm cup, as in the paper; resumable);
2. reads the per-stage pass rates (:func:`simmees.datasets.stats.collect_stats`) into the
   paper's layout, next to the paper's own figures (:data:`PAPER_TABLE_II`, quoted, not ours);
3. checks the paper's three qualitative findings (:func:`check_findings`);
4. for a seeded sample of candidates where an ablation variant's label disagrees with the
   method's label, reruns the clutter trial at full fidelity (``DynamicsConfig.fast = False``)
   and counts how often each variant — and the method — was wrong (:func:`false_positive_study`).
   The reference label is the method's analytic stages ∧ that full-fidelity trial: the simulator
   does not model air leaks or the difference between gripper models by itself, so the analytic
   stages of the method stay part of the reference; the trial alone is reported as well;
5. writes ``DIR/ablation.json`` and ``DIR/reproduction.md``.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import logging
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from simmees import stages
from simmees.assets.end_effectors import get_end_effector
from simmees.assets.library import load_library
from simmees.config import Config, config_from_manifest, get_preset
from simmees.datasets.format import read_scene, scene_filename
from simmees.datasets.manifest import read_manifest
from simmees.datasets.stats import DatasetStats, StageRow, collect_stats

log = logging.getLogger(__name__)

__all__ = ["PAPER_TABLE_II", "FAITHFUL_JAW_DENSITY", "FAITHFUL_JAW_ITERATIONS",
           "AUTHORS_STANDOFFS", "PHYSX_DEFAULT_FRICTION", "ablation_config", "faithful_config",
           "authors_standoffs",
           "failure_breakdown", "trial_outcomes", "jaw_start_overlap", "target_contacts",
           "variant_labels", "check_findings", "splice_doc",
           "false_positive_study", "run_ablation", "render_markdown", "AblationReport"]

#: The paper's Table II (Fetch gripper, 1.5 cm cup; 500 Isaac Sim scenes), in percent:
#: (collision, seal or None, simulation, false positives as the paper words it). Quoted.
PAPER_TABLE_II: dict[str, tuple[float, float | None, float, str]] = {
    "Sim-Suction-DexNetModel": (57.17, 28.26, 84.37, "High"),
    "Sim-Suction-SingleObjectDynamics": (57.83, 14.73, 95.42, "High"),
    "Sim-Suction": (58.05, 14.11, 88.73, "Low"),
    "Sim-Grasp-Simplified-Gripper": (21.11, None, 12.34, "High"),
    "Sim-Grasp-SingleObjectDynamics": (3.42, None, 77.66, "High"),
    "Sim-Grasp": (3.46, None, 51.05, "Low"),
}
#: the paper's row order, with the end effector each row is measured on
ROWS: list[tuple[str, str]] = [
    ("suction_15mm", "Sim-Suction-DexNetModel"),
    ("suction_15mm", "Sim-Suction-SingleObjectDynamics"),
    ("suction_15mm", "Sim-Suction"),
    ("fetch", "Sim-Grasp-Simplified-Gripper"),
    ("fetch", "Sim-Grasp-SingleObjectDynamics"),
    ("fetch", "Sim-Grasp"),
]


def ablation_config(base: Config | None = None, scenes: int = 20) -> Config:
    """The study's config: the ``demo`` preset (or ``base``) with ablations on, the Fetch
    gripper and the 1.5 cm cup only, 1–20 objects per scene (the paper's), one small frame per
    scene (the candidates come from the fused cloud, not the frames) and more candidates per
    object than the demo. ``base`` given: only ablations, end effectors and the scene count are
    forced."""
    if base is None:
        cfg = get_preset("demo")
        cfg.scene.min_objects = 1
        cfg.scene.max_objects = 20
        cfg.frames.frames_per_scene = 1
        cfg.frames.camera.width = 320
        cfg.frames.camera.height = 240
        cfg.candidates.suction_points_per_object = 30
        cfg.candidates.grasp_points_per_object = 8
        cfg.candidates.grasp_rotations = 4
        cfg.candidates.grasp_standoffs = 2
    else:
        cfg = copy.deepcopy(base)
    cfg.end_effectors = ["fetch", "suction_15mm"]
    cfg.ablations = True
    cfg.num_scenes = scenes
    return cfg


#: kg/m³ of every object in the faithful parallel-jaw trials: the built-in library's median
#: calibrated density (589 kg/m³, :mod:`simmees.assets.density`), not the authors' 50. A
#: departure from their code because Bullet is not PhysX: at 50 kg/m³ the targets weigh a few
#: grams against 80 g fingers closing with 60 N and pybullet's jaws squeeze them out or close
#: through them (docs/reproduction.md, measured); PhysX holds them.
FAITHFUL_JAW_DENSITY = 600.0
#: constraint-solver iterations of the faithful jaw trials (Bullet's 50 let the fingers close
#: through targets of a few tens of grams; docs/reproduction.md)
FAITHFUL_JAW_ITERATIONS = 300
#: how far past the sampled point the fingertips reach in the authors' code (m; "7 standoffs
#: (1-7 cm)", ``reference.md``). Not part of :func:`faithful_config`: the paper says "from 0 to
#: d" (6 cm for the Fetch), and where the paper speaks its statement stays;
#: :func:`authors_standoffs` gives their range for a measurement
AUTHORS_STANDOFFS = (0.01, 0.07)
#: the static and dynamic mu of PhysX's default material (what Isaac Sim gives a body without a
#: physics material: the authors' code sets none)
PHYSX_DEFAULT_FRICTION = 0.5

#: the mass and friction bin edges of :func:`failure_breakdown` (kg; Coulomb mu)
MASS_EDGES = (0.05, 0.2, 0.5)
MU_EDGES = (0.2, 0.4, 0.7)


def faithful_config(cfg: Config, jaw_density: float = FAITHFUL_JAW_DENSITY) -> Config:
    """``cfg`` (a copy) changed to follow the authors' released code where the paper is silent
    (``docs/reproduction.md``, "The paper-faithful configuration"; ``reference.md``):

    * masses: one density for every object (``mass_model = "authors"``), 100 kg/m³ (their
      suction scenes); the parallel-jaw trials scale every mass to ``jaw_density`` kg/m³ (one
      scene set serves both end effectors, since a uniform-density pile at rest stays at rest
      under any density: :func:`simmees.generation.dynamics.floor_drop.scale_masses`). Their
      grasp scenes used 50 kg/m³; the default :data:`FAITHFUL_JAW_DENSITY` departs from it
      because pybullet's jaws do not hold such light objects;
    * parallel jaws: no shake, and their trial: the gripper held still while the floor drops
      20 cm over 1 s, success = the target fell at most 10 cm (``jaw_trial = "floor_drop"``);
    * suction: lift to 30 cm, success = rose at least 10 cm, no sideways move;
    * parallel-jaw contacts as PhysX makes them where their code sets nothing: the fingers'
      mu is PhysX's default material's (0.5) and combines with the target's by PhysX's default
      rule, the average (``jaw_friction_combine = "average"``, ``finger_friction = 0.5``;
      Bullet multiplies); and the solver iterates enough to keep the 60 N fingers out of light
      or thin targets (``jaw_solver_iterations = 300``; at Bullet's 50 they close through
      them: docs/reproduction.md, "Why the faithful jaw trials fail");
    * something between the fingers as their analytic check asks it: a 1 cm cube in the middle
      of the fingers must meet an object (``collision.closing_check = "mid_cube"``; ours asks
      for ``min_points_between_fingers`` target samples anywhere between the pads);
    * their cup approach check, the paper's "casting rays along the x-axis from each vertex":
      rays along the normal from the lip ring must hit nothing (``seal.approach_check =
      "ring_rays"``; ours sweeps the cup and its shaft).

    Kept: the paper's own statements (mu drawn in [0, 1], 1-20 objects, standoffs "from 0 to
    d": their code's 1-7 cm, :data:`AUTHORS_STANDOFFS`, is measured in docs/reproduction.md,
    not applied) and our cup limits and time step (docs/reproduction.md lists why)."""
    cfg = copy.deepcopy(cfg)
    cfg.scene.mass_model = "authors"
    cfg.scene.authors_density = 100.0
    cfg.collision.closing_check = "mid_cube"
    cfg.seal.approach_check = "ring_rays"
    d = cfg.dynamics
    d.jaw_trial = "floor_drop"
    d.jaw_mass_scale = float(jaw_density) / cfg.scene.authors_density
    d.shake = False
    d.floor_drop_distance, d.floor_drop_duration, d.floor_fall_limit = 0.20, 1.0, 0.10
    d.lift_height, d.min_lift = 0.30, 0.10
    d.move_distance = 0.0
    d.jaw_solver_iterations = FAITHFUL_JAW_ITERATIONS
    d.jaw_friction_combine, d.finger_friction = "average", PHYSX_DEFAULT_FRICTION
    return cfg


def authors_standoffs(cfg: Config, end_effector: str = "fetch") -> Config:
    """``cfg`` (a copy) with the authors' code's standoffs (:data:`AUTHORS_STANDOFFS`: the
    fingertips 1-7 cm past the sampled point) as fractions of ``end_effector``'s finger
    depth (``candidates.grasp_standoff_range``)."""
    cfg = copy.deepcopy(cfg)
    finger = get_end_effector(end_effector).spec.finger_depth
    cfg.candidates.grasp_standoff_range = tuple(v / finger for v in AUTHORS_STANDOFFS)
    return cfg


def _standoff_note(cfg: dict[str, Any]) -> str:
    """", Fetch standoffs a-b cm" (", ... (the authors' code)" for theirs) for a report whose
    Fetch standoffs are not the paper's [0, d]; "" for the paper's."""
    lo, hi = cfg.get("candidates", {}).get("grasp_standoff_range", (0.0, 1.0))
    if (lo, hi) == (0.0, 1.0):
        return ""
    d = get_end_effector("fetch").spec.finger_depth
    source = " (the authors' code)" if np.allclose([lo * d, hi * d], AUTHORS_STANDOFFS) else ""
    return f", Fetch standoffs {100 * lo * d:g}–{100 * hi * d:g} cm{source}"


def _bin_label(k: int, edges: tuple[float, ...], unit: str = "") -> str:
    """The name of bin ``k`` (``np.searchsorted(edges, v, side="right")``) of ``edges``:
    "<a", "a-b", ..., ">=z" (with ``unit``)."""
    if k == 0:
        return f"<{edges[0]:g}{unit}"
    if k == len(edges):
        return f">={edges[-1]:g}{unit}"
    return f"{edges[k - 1]:g}-{edges[k]:g}{unit}"


def failure_breakdown(mass: np.ndarray, mu: np.ndarray, reason: np.ndarray,
                      mass_edges: tuple[float, ...] = MASS_EDGES,
                      mu_edges: tuple[float, ...] = MU_EDGES) -> dict[str, dict[str, dict]]:
    """Trial outcomes per target-mass bin and per target-friction bin.

    Args:
        mass, mu, reason: (T,) per trial: the target's mass (kg), its Coulomb mu and the trial's
            reason code (``"success"`` or a failure, :data:`~simmees.generation.dynamics.
            trials.REASONS`).

    Returns:
        ``{"mass": {bin: {"trials": n, "success": share, <reason>: count, ...}}, "mu": ...}``,
        bins in increasing order, only bins holding a trial.
    """
    mass, mu = np.asarray(mass, float).ravel(), np.asarray(mu, float).ravel()
    reason = np.asarray(reason).astype(str).ravel()
    if not len(mass) == len(mu) == len(reason):
        raise ValueError("mass, mu and reason must have one entry per trial")
    out: dict[str, dict[str, dict]] = {}
    for key, values, edges, unit in (("mass", mass, mass_edges, " kg"), ("mu", mu, mu_edges, "")):
        bins = np.searchsorted(np.asarray(edges), values, side="right")
        table: dict[str, dict] = {}
        for k in range(len(edges) + 1):
            sel = bins == k
            if not sel.any():
                continue
            label = _bin_label(k, edges, unit)
            counts = Counter(reason[sel].tolist())
            row: dict = {"trials": int(sel.sum()),
                         "success": counts.get("success", 0) / int(sel.sum())}
            row.update({r: c for r, c in sorted(counts.items()) if r != "success"})
            table[label] = row
        out[key] = table
    return out


def trial_outcomes(data: str | Path, ee: str, method: str = "Sim-Grasp"
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mass, mu, reason) of every trial of ``method``'s row for ``ee`` (clutter trials on
    candidates that passed the method's analytic stages; ``...-SingleObjectDynamics``: the
    single-object trials on the same candidates). ``mass`` is the target's mass in the trial
    (kg): a parallel-jaw trial's is the scene's times ``dynamics.jaw_mass_scale``."""
    data = Path(data)
    man, cfg = _load(data)
    single = method.endswith("SingleObjectDynamics")
    trial = stages.DYNAMICS_SINGLE if single else stages.DYNAMICS
    masses, mus, reasons = [], [], []
    for rec, er, ran in _method_trials(data, int(man["num_scenes"]), ee, (trial,)):
        group = er.dynamics_single if single else er.dynamics
        ids = np.asarray(er.candidates["instance_ids"])[ran]
        inst = rec.instances
        row = {int(i): k for k, i in enumerate(np.asarray(inst["instance_id"]))}
        k = np.array([row[int(i)] for i in ids])
        scale = 1.0 if er.kind == "suction" else float(cfg.dynamics.jaw_mass_scale)
        masses.append(np.asarray(inst["mass"], float)[k] * scale)
        mus.append(np.asarray(inst["friction"], float)[k])
        reasons.append(np.asarray(group["reason"]).astype(str)[ran])
    if not masses:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype="<U10")
    return np.concatenate(masses), np.concatenate(mus), np.concatenate(reasons)


def _method_trials(data: Path, n: int, ee: str,
                   trials: tuple[str, ...] = (stages.DYNAMICS,)
                   ) -> Iterator[tuple[Any, Any, np.ndarray]]:
    """(scene record, ``ee``'s record, indices of the method's analytic passes on which every
    trial stage of ``trials`` ran) of every readable scene file holding such passes."""
    for sid in range(n):
        path = data / "scenes" / scene_filename(sid)
        if not path.exists():
            continue
        try:
            rec = read_scene(path, frames=False)
        except ValueError:  # an unreadable scene file: verify names it, the study skips it
            continue
        er = rec.end_effectors.get(ee)
        if er is None:
            continue
        ran = stages.passed(er.stages, stages.analytic_stages(er.kind))
        for name in trials:
            ran &= er.stages[name] >= 0
        if ran.any():
            yield rec, er, np.flatnonzero(ran)


def jaw_start_overlap(data: str | Path, ee: str = "fetch") -> dict[str, dict[str, int]]:
    """Where the jaw trials start: per trial of the ``Sim-Grasp`` row (clutter trials on the
    method's analytic passes), whether a finger at the grasp pose with the jaws open already
    overlaps (penetrates by more than 1 mm) the target's *collision shape* — the convex
    decomposition the simulator uses, which is fuller than the true mesh the analytic collision
    check passed. Returns ``{"overlap": {reason: count}, "clear": {reason: count}}``."""
    import pybullet as pb

    from simmees.generation.dynamics.gripper_body import GripperBody
    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene import Scene
    from simmees.generation.scene.world import build_world

    data = Path(data)
    man, cfg = _load(data)
    library = load_library(cfg.library)
    out: dict[str, Counter[str]] = {"overlap": Counter(), "clear": Counter()}
    client, _ = connect()
    try:
        for rec, er, ran in _method_trials(data, int(man["num_scenes"]), ee):
            if er.kind == "suction":
                continue
            pb.resetSimulation(physicsClientId=client)  # one scene's bodies at a time
            world = build_world(client, Scene.from_record(rec), library)
            g = GripperBody(client, ee)
            c = er.candidates
            reasons = np.asarray(er.dynamics["reason"]).astype(str)
            for i in ran:
                T = np.array(c["poses"][i], dtype=np.float64)
                T[:3, 3] += T[:3, 0] * float(c["depths"][i])     # body frame: tips at x = 0
                g.place(T, float(c["widths"][i]))
                b = world.bodies[int(c["instance_ids"][i])]
                pts = [p for link in g.fingers
                       for p in pb.getClosestPoints(g.body, b, 0.0, linkIndexA=link,
                                                    physicsClientId=client)]
                hit = any(p[8] < -0.001 for p in pts)
                out["overlap" if hit else "clear"][str(reasons[i])] += 1
    finally:
        disconnect(client)
    return {k: dict(v.most_common()) for k, v in out.items()}


def target_contacts(data: str | Path, ee: str) -> dict[str, dict[str, int]]:
    """The clutter and single-object trials of ``ee`` (its method's analytic passes where both
    ran) by whether the target, in the settled pile, touches another object (a contact point
    within 1 mm; the ground does not count): ``{"alone" | "touching": {"trials": n,
    "clutter": successes, "single": successes}}``. Clutter can only change a trial through
    the objects the target touches or that the gripper meets."""
    import pybullet as pb

    from simmees.generation.physics import connect, disconnect
    from simmees.generation.scene import Scene
    from simmees.generation.scene.world import build_world

    data = Path(data)
    man, cfg = _load(data)
    library = load_library(cfg.library)
    out = {k: {"trials": 0, "clutter": 0, "single": 0} for k in ("alone", "touching")}
    client, _ = connect()
    try:
        for rec, er, ran in _method_trials(data, int(man["num_scenes"]), ee,
                                           (stages.DYNAMICS, stages.DYNAMICS_SINGLE)):
            pb.resetSimulation(physicsClientId=client)
            world = build_world(client, Scene.from_record(rec), library)
            pb.performCollisionDetection(physicsClientId=client)
            ids = np.asarray(er.candidates["instance_ids"])
            for i in ran:
                b = world.bodies[int(ids[i])]
                touching = any(c[2] not in (b, world.ground) and c[8] < 0.001 for c in
                               pb.getContactPoints(bodyA=b, physicsClientId=client))
                row = out["touching" if touching else "alone"]
                row["trials"] += 1
                row["clutter"] += int(er.stages["dynamics"][i] == 1)
                row["single"] += int(er.stages["dynamics_single"][i] == 1)
    finally:
        disconnect(client)
    return out


def variant_labels(kind: str, st: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-candidate final label (bool) of the method and of each ablation variant, from the
    stored stages: the variant swaps exactly one stage (module docstring of stats.py)."""
    return {row: stages.passed(st, names) for row, names in stages.variant_stages(kind).items()}


def _row(stats: DatasetStats, ee: str, method: str) -> StageRow | None:
    return next((r for r in stats.rows if r.end_effector == ee and r.method == method), None)


def check_findings(stats: DatasetStats) -> list[dict[str, Any]]:
    """The paper's three qualitative findings on our rates: each ``{finding, ours, holds}``."""
    def rate(ee, method, col):
        r = _row(stats, ee, method)
        return None if r is None else r.rates()[col]

    checks = [
        ("Dex-Net passes more seals than the spider web (1.5 cm cup)",
         rate("suction_15mm", "Sim-Suction-DexNetModel", 1),
         rate("suction_15mm", "Sim-Suction", 1)),
        ("single-object dynamics passes more trials than clutter (1.5 cm cup)",
         rate("suction_15mm", "Sim-Suction-SingleObjectDynamics", 2),
         rate("suction_15mm", "Sim-Suction", 2)),
        ("single-object dynamics passes more trials than clutter (Fetch)",
         rate("fetch", "Sim-Grasp-SingleObjectDynamics", 2), rate("fetch", "Sim-Grasp", 2)),
        ("the primitive gripper passes more collision checks than the mesh gripper (Fetch)",
         rate("fetch", "Sim-Grasp-Simplified-Gripper", 0), rate("fetch", "Sim-Grasp", 0)),
    ]
    out = []
    for text, variant, method in checks:
        holds = None if variant is None or method is None else bool(variant > method)
        out.append({"finding": text, "variant": variant, "method": method, "holds": holds})
    return out


def _load(data: Path) -> tuple[dict, Config]:
    man = read_manifest(data)
    return man, config_from_manifest(man["config"])


def _effector_groups(data: Path, n: int, ee: str) -> Iterator[tuple[int, h5py.Group]]:
    """(scene id, open ``end_effectors/<ee>`` group) of every complete scene file holding ``ee``."""
    for sid in range(n):
        path = data / "scenes" / scene_filename(sid)
        if not path.exists():
            continue
        with h5py.File(path, "r") as f:
            if bool(f.attrs.get("complete", False)) and ee in f["end_effectors"]:
                yield sid, f["end_effectors"][ee]


def _stages_per_scene(data: Path, n: int, ee: str) -> list[tuple[int, str, dict]]:
    return [(sid, str(g.attrs["kind"]), {k: v[()] for k, v in g["stages"].items()})
            for sid, g in _effector_groups(data, n, ee)]


def disagreements(data: str | Path, ee: str) -> dict[str, list[tuple[int, int]]]:
    """Per ablation variant, every (scene id, candidate row) where its label differs from the
    method's label."""
    data = Path(data)
    man, _ = _load(data)
    out: dict[str, list[tuple[int, int]]] = {}
    for sid, kind, st in _stages_per_scene(data, int(man["num_scenes"]), ee):
        labels = variant_labels(kind, st)
        for name, lab in labels.items():
            if name != "method":
                rows = np.flatnonzero(lab != labels["method"])
                out.setdefault(name, []).extend((sid, int(i)) for i in rows)
    return out


@dataclass
class VariantCheck:
    """One variant's sample: counts against the full-fidelity reference."""

    variant: str
    disagreeing: int
    sampled: int
    variant_wrong: int = 0
    variant_false_pos: int = 0
    variant_false_neg: int = 0
    method_wrong: int = 0
    method_false_pos: int = 0
    method_false_neg: int = 0
    trial_success: int = 0
    reasons: dict[str, int] = field(default_factory=dict)


def false_positive_study(data: str | Path, ee: str, sample: int = 30, seed: int = 0,
                         client: int | None = None) -> tuple[list[VariantCheck], float]:
    """Rerun, at full fidelity and with the whole pile dynamic, the clutter trial of up to
    ``sample`` seeded candidates per ablation variant where the variant's label and the
    method's disagree. Returns the per-variant counts and the seconds spent."""
    from simmees.generation import physics
    from simmees.generation.dynamics.trials import simulate_grasps
    from simmees.generation.scene import Scene

    data = Path(data)
    man, cfg = _load(data)
    library = load_library(cfg.library)
    full = dataclasses.replace(cfg.dynamics, fast=False)
    rng = np.random.default_rng(seed)
    picks: dict[str, list[tuple[int, int]]] = {}
    dis = disagreements(data, ee)
    for name, rows in sorted(dis.items()):
        take = rng.permutation(len(rows))[:sample]
        picks[name] = [rows[i] for i in sorted(take)]
    todo = sorted({p for rows in picks.values() for p in rows})
    truth: dict[tuple[int, int], tuple[bool, bool, str, dict[str, bool]]] = {}
    t0 = time.perf_counter()
    own = client is None
    if own:
        client, _ = physics.connect()
    try:
        for sid in sorted({s for s, _ in todo}):
            rows = np.array([i for s, i in todo if s == sid])
            rec = read_scene(data / "scenes" / scene_filename(sid), frames=False)
            er = rec.end_effectors[ee]
            c = er.candidates
            kw = {} if er.kind == "suction" else {"widths": c["widths"][rows],
                                                   "depths": c["depths"][rows]}
            res = simulate_grasps(Scene.from_record(rec), library, ee, c["poses"][rows],
                                  mode="clutter", config=full, client=client,
                                  target_ids=c["instance_ids"][rows], **kw)
            labels = variant_labels(er.kind, er.stages)
            analytic = stages.passed(er.stages, stages.analytic_stages(er.kind))
            for j, i in enumerate(rows):
                ok = bool(res.success[j])
                truth[(sid, int(i))] = (bool(analytic[i]) and ok, ok, str(res.reason[j]),
                                        {k: bool(v[i]) for k, v in labels.items()})
            log.info("scene %d: %d full-fidelity trials (%.0f s so far)", sid, len(rows),
                     time.perf_counter() - t0)
    finally:
        if own:
            physics.disconnect(client)
    checks = []
    for name, rows in picks.items():
        vc = VariantCheck(name, len(dis[name]), len(rows))
        reasons: Counter[str] = Counter()
        for key in rows:
            ref, trial, why, lab = truth[key]
            vc.trial_success += int(trial)
            reasons[why or "?"] += 1
            for who, pre in ((lab[name], "variant"), (lab["method"], "method")):
                setattr(vc, f"{pre}_wrong", getattr(vc, f"{pre}_wrong") + int(who != ref))
                setattr(vc, f"{pre}_false_pos",
                        getattr(vc, f"{pre}_false_pos") + int(who and not ref))
                setattr(vc, f"{pre}_false_neg",
                        getattr(vc, f"{pre}_false_neg") + int(ref and not who))
        vc.reasons = dict(reasons.most_common())
        checks.append(vc)
    return checks, time.perf_counter() - t0


def _breakdown(data: Path, n: int) -> dict[str, dict[str, int]]:
    """Where single-object and clutter dynamics disagree, the trial outcome that decided it."""
    out: dict[str, dict[str, int]] = {}
    for ee in ("fetch", "suction_15mm"):
        c_only: Counter[str] = Counter()
        s_only: Counter[str] = Counter()
        for _, g in _effector_groups(data, n, ee):
            d, s = g["stages/dynamics"][()], g["stages/dynamics_single"][()]
            rc = g["dynamics/reason"][()].astype(str)
            rs = g["dynamics_single/reason"][()].astype(str)
            c_only.update(rs[(d == 1) & (s == 0)].tolist())
            s_only.update(rc[(d == 0) & (s == 1)].tolist())
        out[ee] = {"clutter_ok_single_failed": dict(c_only.most_common()),
                   "single_ok_clutter_failed": dict(s_only.most_common())}
    return out


@dataclass
class AblationReport:
    """Everything ``reproduction.md`` shows; also saved as ``ablation.json``."""

    out: str
    scenes: int
    frames: int
    rows: list[dict[str, Any]]
    findings: list[dict[str, Any]]
    checks: dict[str, list[dict[str, Any]]]
    breakdown: dict[str, dict[str, dict[str, int]]]
    levels: dict[int, int]
    config: dict[str, Any]
    seconds: dict[str, float]
    command: str = ""
    #: "end effector/method" -> :func:`failure_breakdown` of that row's trials
    bins: dict[str, dict[str, dict]] = field(default_factory=dict)
    faithful: bool = False
    #: :func:`jaw_start_overlap` of the Fetch's Sim-Grasp trials
    overlap: dict[str, dict[str, int]] = field(default_factory=dict)
    #: end effector -> :func:`target_contacts`
    contacts: dict[str, dict[str, dict[str, int]]] = field(default_factory=dict)


def _table_rows(stats: DatasetStats) -> list[dict[str, Any]]:
    rows = []
    for ee, method in ROWS:
        r = _row(stats, ee, method)
        rates = (None, None, None) if r is None else r.rates()
        rows.append({"method": method, "end_effector": ee,
                     "candidates": 0 if r is None else r.candidates,
                     "collision": rates[0], "seal": rates[1], "simulation": rates[2],
                     "simulated": 0 if r is None else r.simulated,
                     "paper": list(PAPER_TABLE_II[method])})
    return rows


def run_ablation(out: str | Path, scenes: int = 20, cfg: Config | None = None,
                 workers: int | None = None, sample: int = 30, seed: int = 0,
                 progress: bool = True, command: str = "", faithful: bool = False,
                 generation_seed: int | None = None,
                 their_standoffs: bool = False) -> AblationReport:
    """The whole study (module docstring); ``cfg`` overrides :func:`ablation_config`'s base;
    ``faithful``: :func:`faithful_config` on top; ``generation_seed``: the scenes' seed;
    ``their_standoffs``: the Fetch's standoffs of the authors' code
    (:func:`authors_standoffs`)."""
    from simmees.config import config_to_dict
    from simmees.generation.run.driver import generate

    out = Path(out)
    data = out / "data"
    cfg = ablation_config(cfg, scenes)
    if faithful:
        cfg = faithful_config(cfg)
    if their_standoffs:
        cfg = authors_standoffs(cfg)
    if generation_seed is not None:
        cfg.seed = int(generation_seed)
    t0 = time.perf_counter()
    summary = generate(cfg, data, workers=workers, progress=progress)
    if summary.failed:
        log.warning("%d scene(s) failed: %s", len(summary.failed), summary.failed)
    man = read_manifest(data)
    t_gen = sum(float(e.get("seconds") or 0.0) for e in man["scenes"].values())
    log.info("generation: %.0f s this call, %.0f s of scene compute in all",
             time.perf_counter() - t0, t_gen)
    stats = collect_stats(data)
    checks, t_fp = {}, 0.0
    for ee in ("suction_15mm", "fetch"):
        got, secs = false_positive_study(data, ee, sample=sample, seed=seed)
        checks[ee] = [dataclasses.asdict(c) for c in got]
        t_fp += secs
    report = AblationReport(
        out=str(out), scenes=stats.scenes, frames=stats.frames, rows=_table_rows(stats),
        findings=check_findings(stats), checks=checks,
        breakdown=_breakdown(data, cfg.num_scenes), levels=stats.levels,
        config=config_to_dict(cfg),
        seconds={"generate": round(t_gen, 1), "full_fidelity_trials": round(t_fp, 1)},
        command=command, faithful=faithful,
        bins={f"{ee}/{m}": failure_breakdown(*trial_outcomes(data, ee, m))
              for ee, m in ROWS if not m.endswith(("DexNetModel", "Simplified-Gripper"))},
        overlap=jaw_start_overlap(data, "fetch"),
        contacts={ee: target_contacts(data, ee) for ee in ("fetch", "suction_15mm")})
    (out / "ablation.json").write_text(json.dumps(dataclasses.asdict(report), indent=1))
    (out / "reproduction.md").write_text(render_markdown(report))
    log.info("wrote %s and %s", out / "ablation.json", out / "reproduction.md")
    return report


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.2f} %"


def _ppct(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f} %"


def _frac(a: int, b: int) -> str:
    return "-" if not b else f"{a}/{b} ({100 * a / b:.0f} %)"


def render_markdown(report: AblationReport) -> str:
    """The generated part of ``docs/reproduction.md``: table, findings, false-positive study."""
    cfg = report.config
    lines = [
        f"Generated by `{report.command or 'simmees ablation'}` — {report.scenes} scenes, "
        f"{report.frames} frames, objects per level L1/L2/L3 "
        f"{report.levels.get(1, 0)}/{report.levels.get(2, 0)}/{report.levels.get(3, 0)}, "
        f"{cfg['scene']['min_objects']}–{cfg['scene']['max_objects']} objects per scene, "
        f"seed {cfg['seed']}{', paper-faithful configuration' if report.faithful else ''}"
        f"{_standoff_note(cfg)}; "
        f"{report.seconds['generate']:.0f} s of scene compute, full-fidelity "
        f"reruns {report.seconds['full_fidelity_trials']:.0f} s wall (2 shared CPU cores).",
        "",
        "### Table II — ours beside the paper's",
        "",
        "Rates as in the paper (§IV-D): collision = passes / candidates; seal = collision ∧ seal "
        "/ collision; simulation = successful trials / trials run on the row's analytic passes. "
        "*Paper* columns are quoted from the paper's Table II (500 Isaac Sim scenes, Fetch "
        "gripper, 1.5 cm cup); *ours* are measured on this run. The paper's false-positive "
        "column is qualitative; ours is the measured share of wrong labels in the rerun sample "
        "below.",
        "",
        "| method | collision (ours / paper) | seal (ours / paper) | simulation (ours / paper) "
        "| trials | false positives (ours / paper) |",
        "|---|---|---|---|---|---|",
    ]
    variant_fp: dict[tuple[str, str], str] = {}
    method_fp: dict[str, list[str]] = {}
    for ee, vcs in report.checks.items():
        for vc in vcs:
            variant_fp[(ee, vc["variant"])] = _frac(vc["variant_false_pos"], vc["sampled"])
            method_fp.setdefault(ee, []).append(
                f"vs {vc['variant']}: {_frac(vc['method_false_pos'], vc['sampled'])}")
    for r in report.rows:
        p = r["paper"]
        suffix = r["method"].split("-", 2)[-1] if r["method"].count("-") >= 2 else None
        if suffix in stages.VARIANTS:
            mine = variant_fp.get((r["end_effector"], suffix), "-")
        else:
            mine = "; ".join(method_fp.get(r["end_effector"], [])) or "-"
        name = f"**{r['method']}**" if suffix not in stages.VARIANTS else r["method"]
        lines.append(f"| {name} | {_pct(r['collision'])} / {_ppct(p[0])} | "
                     f"{_pct(r['seal'])} / {_ppct(p[1])} | {_pct(r['simulation'])} / "
                     f"{_ppct(p[2])} | {r['simulated']} | {mine} / {p[3]} |")
    cands = sorted({f"{r['end_effector']} {r['candidates']}" for r in report.rows})
    lines += ["", f"Candidates (the same for every row of an end effector): {', '.join(cands)}.",
              "", "### The paper's qualitative findings on this run", "",
              "| finding | variant | method | holds |", "|---|---|---|---|"]
    for f in report.findings:
        verdict = {True: "yes", False: "**no**", None: "n/a"}[f["holds"]]
        lines.append(f"| {f['finding']} | {_pct(f['variant'])} | {_pct(f['method'])} | "
                     f"{verdict} |")
    lines += ["", "### False positives made visible: full-fidelity reruns", "",
              "For each ablation variant, a seeded sample of the candidates where its label "
              "and the method's label disagree; each gets the clutter trial again with "
              "`DynamicsConfig.fast = False` (no frozen bodies, every step checked). Reference "
              "label = the method's analytic stages ∧ that trial (the simulator models neither "
              "air leaks nor a different gripper model on its own). *Trial alone* = the rerun "
              "trial's success, whatever the analytic stages said.", "",
              "| end effector | variant | disagreeing | sampled | variant wrong (FP / FN) | "
              "method wrong (FP / FN) | trial alone succeeded | rerun outcomes |",
              "|---|---|---|---|---|---|---|---|"]
    for ee, vcs in report.checks.items():
        for vc in vcs:
            why = ", ".join(f"{k} {v}" for k, v in vc["reasons"].items())
            lines.append(
                f"| {ee} | {vc['variant']} | {vc['disagreeing']} | {vc['sampled']} | "
                f"{_frac(vc['variant_wrong'], vc['sampled'])} ({vc['variant_false_pos']} / "
                f"{vc['variant_false_neg']}) | {_frac(vc['method_wrong'], vc['sampled'])} "
                f"({vc['method_false_pos']} / {vc['method_false_neg']}) | "
                f"{_frac(vc['trial_success'], vc['sampled'])} | {why} |")
    lines += ["", "### Where single-object and clutter dynamics disagree (all trials)", "",
              "| end effector | clutter succeeded, single failed: single's outcome | "
              "single succeeded, clutter failed: clutter's outcome |", "|---|---|---|"]
    for ee, b in report.breakdown.items():
        def fmt(d):
            return ", ".join(f"{k} {v}" for k, v in d.items()) or "none"
        lines.append(f"| {ee} | {fmt(b['clutter_ok_single_failed'])} | "
                     f"{fmt(b['single_ok_clutter_failed'])} |")
    if report.overlap:
        lines += ["", "### Fetch trials by where they start", "",
                  "Each Sim-Grasp trial, by whether a finger at the grasp pose with the jaws "
                  "open already penetrates (> 1 mm) the target's collision shape (its convex "
                  "pieces; the analytic check passed the true mesh):", "",
                  "| start | trials | outcomes |", "|---|---|---|"]
        for k, d in report.overlap.items():
            lines.append(f"| {k} | {sum(d.values())} | "
                         f"{', '.join(f'{r} {n}' for r, n in d.items()) or 'none'} |")
    if report.contacts:
        lines += ["", "### Trials by whether the target touches another object", "",
                  "The method's trials where both the clutter and the single-object trial ran, "
                  "by whether the target touches another object in the settled pile (within "
                  "1 mm; the ground does not count): success share in clutter and alone.", "",
                  "| end effector | target | trials | clutter success | single success |",
                  "|---|---|---|---|---|"]
        for ee, table in report.contacts.items():
            for k, r in table.items():
                lines.append(f"| {ee} | {k} | {r['trials']} | {_frac(r['clutter'], r['trials'])}"
                             f" | {_frac(r['single'], r['trials'])} |")
    if report.bins:
        lines += ["", "### Trial outcomes per target mass and friction bin", "",
                  "Per row, the trials run (the row's analytic passes) by the target's mass and "
                  "by its Coulomb mu: trials, success share, then the failure reasons "
                  "(`simmees.generation.dynamics.trials.REASONS`).", "",
                  "| row | by | bin | trials | success | failures |", "|---|---|---|---|---|---|"]
        for name, table in report.bins.items():
            for by, rows in table.items():
                for label, row in rows.items():
                    fails = ", ".join(f"{k} {v}" for k, v in row.items()
                                      if k not in ("trials", "success")) or "none"
                    lines.append(f"| {name} | {by} | {label} | {row['trials']} | "
                                 f"{100 * row['success']:.1f} % | {fails} |")
    return "\n".join(lines) + "\n"


BEGIN, END = "<!-- generated by simmees ablation: begin -->", "<!-- generated: end -->"


def splice_doc(path: str | Path, text: str) -> Path:
    """Put ``text`` between the generated markers of the markdown file ``path`` (hand-written
    text around them is kept); a file without markers gets them appended."""
    path = Path(path)
    old = path.read_text() if path.exists() else ""
    block = f"{BEGIN}\n{text}{END}"
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + block + rest.split(END, 1)[1]
    else:
        new = (old + "\n" if old else "") + block + "\n"
    path.write_text(new)
    return path
