"""The analytic verdicts of candidates: one function for labelling and for the evaluator.

:func:`analytic_verdicts` judges given candidates (poses, contact points, targets) with the
method's analytic stages (:mod:`simmees.stages`) and, on request, their ablation variants;
:func:`analyze_scene` first draws the candidates of a settled pile (farthest-point samples,
Darboux frames) and then calls it. :mod:`simmees.eval.judge` calls the same function on a
submission's grasps, so a grasp gets the same verdict whoever proposed it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from simmees import stages as st
from simmees.assets.end_effectors import EndEffector, get_end_effector
from simmees.config import Config
from simmees.generation.analytic.candidates import (
    GraspCandidates,
    SuctionCandidates,
    SurfacePoints,
    grasp_candidates,
    sample_surface_points,
    suction_candidates,
)
from simmees.generation.analytic.collision import (
    check_closing_region,
    check_cup_approach,
    check_gripper_collision,
)
from simmees.generation.analytic.geometry import SceneGeometry
from simmees.generation.analytic.seal import DexNetSeal, SpiderWebSeal

log = logging.getLogger(__name__)

__all__ = ["AnalyticVerdicts", "AnalyticResult", "analytic_verdicts", "analyze_scene"]


#: ``timings(name, wall_s, cpu_s)``: a stage-time collector
Timings = Callable[[str, float, float], None]


def _i8(ok: np.ndarray) -> np.ndarray:
    return np.asarray(ok, dtype=np.int8)


@dataclass
class AnalyticVerdicts:
    """Per-candidate analytic verdicts of one end effector.

    ``stages`` name -> (M,) int8 (1 pass, 0 fail, −1 not evaluated; names in
    :mod:`simmees.stages`): the method's two stages and its ablation variant (−1 unless
    ``ablations``). ``seal_reason`` (suction only) is the (M,) int8
    :class:`~simmees.generation.analytic.seal.SealFailure` code of ``seal``.
    """

    kind: str
    stages: dict[str, np.ndarray]
    seal_reason: np.ndarray | None = None

    @property
    def passed(self) -> np.ndarray:
        """(M,) bool: the method's own analytic stages passed (not the ablations)."""
        return st.passed(self.stages, st.analytic_stages(self.kind))


def analytic_verdicts(
    geometry: SceneGeometry, end_effector: str | EndEffector, config: Config, *,
    poses: np.ndarray, points: np.ndarray, normals: np.ndarray, targets: np.ndarray,
    widths: np.ndarray | None = None, depths: np.ndarray | None = None,
    ablations: bool = False, chunk_size: int | None = None, timings: Timings | None = None,
) -> AnalyticVerdicts:
    """Analytic verdicts of M candidates of one end effector on the static twin ``geometry``.

    Parallel jaw: ``poses`` (M, 4, 4) T_world_grasp, ``widths``/``depths`` (M,) m; stages
    ``collision`` (detailed gripper mesh) and ``closing_region`` (≥ the configured points of
    ``targets`` between the fingers), ``collision_primitive`` with ``ablations``. Suction: world
    contact ``points`` and outward ``normals`` (M, 3); stages ``approach`` (cup and shaft along
    the approach) and ``seal`` (spider web on ``targets``), ``seal_dexnet`` with ``ablations``.
    ``targets`` (M,) instance ids ≥ 1. Settings from ``config.collision`` / ``config.seal``.

    The candidates are judged ``chunk_size`` at a time (default ``config.chunk_size``), so the
    checks' working memory is O(chunk) whatever M; every verdict depends on its own candidate
    only, so the arrays are the same for any chunk size. ``timings(name, wall_s, cpu_s)`` is
    called for each check of each chunk (names ``<end effector>/<stage>``).
    """
    ee = get_end_effector(end_effector) if isinstance(end_effector, str) else end_effector
    m = len(targets)
    size = max(1, int(config.chunk_size if chunk_size is None else chunk_size))
    stages = {name: np.full(m, -1, np.int8)
              for name in (*st.analytic_stages(ee.kind), st.analytic_ablation(ee.kind)[0])}
    reason = np.zeros(m, np.int8) if ee.is_suction else None

    def rows(a: np.ndarray | None, sl: slice) -> np.ndarray | None:
        return None if a is None else np.asarray(a)[sl]

    for start in range(0, m, size):
        sl = slice(start, min(m, start + size))
        part, why = _verdicts_chunk(
            geometry, ee, config, rows(poses, sl), rows(points, sl), rows(normals, sl),
            np.asarray(targets)[sl], rows(widths, sl), rows(depths, sl), ablations, timings)
        for name, v in part.items():
            stages[name][sl] = v
        if reason is not None:
            reason[sl] = why
    return AnalyticVerdicts(ee.kind, stages, reason)


def _verdicts_chunk(
    geometry: SceneGeometry, ee: EndEffector, config: Config, poses, points, normals, targets,
    widths, depths, ablations: bool, timings: Timings | None = None,
) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """The stages (name -> (m,) int8) and suction seal reasons (m,) of one chunk of m."""
    col, sc = config.collision, config.seal
    m = len(targets)
    ablation = st.analytic_ablation(ee.kind)[0]
    stages = {ablation: np.full(m, -1, np.int8)}

    def timed(stage: str, fn: Callable[[], np.ndarray]) -> np.ndarray:
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        if timings is not None:
            timings(f"{ee.name}/{stage}", time.perf_counter() - w, time.process_time() - c)
        return out

    if ee.is_suction:
        stages["approach"] = _i8(timed("approach", lambda: check_cup_approach(
            geometry, ee, points, normals, sc, tolerance=col.tolerance)))
        diag = timed("seal", lambda: SpiderWebSeal.from_config(ee, sc).diagnose(
            geometry, points, normals, targets))
        stages["seal"] = _i8(diag.ok)
        if ablations:
            stages[ablation] = _i8(timed(ablation, lambda: DexNetSeal.from_config(ee, sc).evaluate(
                geometry, points, normals, targets)))
        return stages, diag.reason
    args = (geometry, ee, poses, widths, depths)
    stages["collision"] = _i8(timed("collision", lambda: check_gripper_collision(
        *args, tolerance=col.tolerance)))
    stages["closing_region"] = _i8(timed("closing_region", lambda: check_closing_region(
        geometry, ee, poses, targets, widths, depths, col.min_points_between_fingers,
        col.closing_check, col.mid_cube_size)))
    if ablations:
        stages[ablation] = _i8(timed(ablation, lambda: check_gripper_collision(
            *args, primitive=True, tolerance=col.tolerance)))
    return stages, None


@dataclass
class AnalyticResult:
    """The candidates of one end effector in a pile and their :class:`AnalyticVerdicts`."""

    candidates: GraspCandidates | SuctionCandidates
    verdicts: AnalyticVerdicts

    @property
    def stages(self) -> dict[str, np.ndarray]:
        return self.verdicts.stages

    @property
    def seal_reason(self) -> np.ndarray | None:
        return self.verdicts.seal_reason

    @property
    def passed(self) -> np.ndarray:
        return self.verdicts.passed


def analyze_scene(
    geometry: SceneGeometry,
    points: np.ndarray,
    normals: np.ndarray,
    instance_ids: np.ndarray,
    end_effectors: Sequence[str | EndEffector] | None,
    config: Config,
    rng: np.random.Generator,
    timings: Timings | None = None,
) -> dict[str, AnalyticResult]:
    """Candidates + analytic verdicts for every end effector, from a world-frame object cloud.

    ``points``/``normals`` (N, 3) and ``instance_ids`` (N,) as in :mod:`.candidates`;
    ``end_effectors`` names or models (None: ``config.end_effectors``). Farthest-point samples
    are drawn once per kind (parallel jaw / suction) and shared by the grippers of that kind.
    ``timings(name, wall_s, cpu_s)``: called for the candidates (``<end effector>/candidates``)
    and each check (see :func:`analytic_verdicts`).
    """
    ees = [get_end_effector(e) if isinstance(e, str) else e
           for e in (config.end_effectors if end_effectors is None else end_effectors)]
    cc = config.candidates
    surf: dict[bool, SurfacePoints] = {}
    out: dict[str, AnalyticResult] = {}
    for ee in ees:
        w, c = time.perf_counter(), time.process_time()
        if ee.is_suction not in surf:
            per = cc.suction_points_per_object if ee.is_suction else cc.grasp_points_per_object
            surf[ee.is_suction] = sample_surface_points(
                points, normals, instance_ids, per, cc.darboux_radius, rng)
        s = surf[ee.is_suction]
        if ee.is_suction:
            cand = suction_candidates(s, ee)
            if timings is not None:
                timings(f"{ee.name}/candidates", time.perf_counter() - w, time.process_time() - c)
            verdicts = analytic_verdicts(
                geometry, ee, config, poses=cand.poses, points=cand.points,
                normals=cand.normals, targets=cand.instance_ids, ablations=config.ablations,
                timings=timings)
        else:
            cand = grasp_candidates(s, ee, cc.grasp_rotations, cc.grasp_standoffs, rng,
                                    cc.grasp_rotation_symmetry, cc.grasp_standoff_range)
            if timings is not None:
                timings(f"{ee.name}/candidates", time.perf_counter() - w, time.process_time() - c)
            verdicts = analytic_verdicts(
                geometry, ee, config, poses=cand.poses, points=cand.points,
                normals=cand.normals, targets=cand.instance_ids, widths=cand.widths,
                depths=cand.depths, ablations=config.ablations, timings=timings)
        out[ee.name] = AnalyticResult(cand, verdicts)
        log.debug("%s: %d candidates, %d pass", ee.name, len(cand), out[ee.name].passed.sum())
    return out
