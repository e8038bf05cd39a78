"""The method's stages: one definition for labelling, storage checks, statistics, studies and
the evaluator (docs/architecture.md).

Every candidate carries one verdict per stage, an int8: 1 pass, 0 fail, −1 not evaluated.
A label is the conjunction of the method's stages of its end-effector kind:

============  ================================  ==========================
kind          analytic stages (in order)        then
============  ================================  ==========================
parallel_jaw  ``collision``, ``closing_region``  ``dynamics`` (clutter)
suction       ``approach``, ``seal``             ``dynamics`` (clutter)
============  ================================  ==========================

The paper's ablations (Table II) swap exactly one stage for a variant, stored beside it:
``collision_primitive`` (simplified gripper) for ``collision``, ``seal_dexnet`` (Dex-Net
8-vertex seal) for ``seal``, ``dynamics_single`` (single-object trial) for ``dynamics``.

Plain data and numpy only: :mod:`simmees.datasets` reads it without a simulator.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = [
    "KINDS", "DYNAMICS", "DYNAMICS_SINGLE", "ANALYTIC", "ANALYTIC_ABLATION", "VARIANTS",
    "analytic_stages", "analytic_ablation", "stored_stages", "variant_stages", "passed", "label",
]

KINDS = ("parallel_jaw", "suction")
DYNAMICS = "dynamics"
DYNAMICS_SINGLE = "dynamics_single"

#: kind -> its method's analytic stages, in the order they run
ANALYTIC: dict[str, tuple[str, str]] = {
    "parallel_jaw": ("collision", "closing_region"),
    "suction": ("approach", "seal"),
}
#: kind -> (its analytic ablation stage, the method stage that one replaces)
ANALYTIC_ABLATION: dict[str, tuple[str, str]] = {
    "parallel_jaw": ("collision_primitive", "collision"),
    "suction": ("seal_dexnet", "seal"),
}
#: the paper's ablation rows (Table II names) -> the stored stage that row swaps in
VARIANTS: dict[str, str] = {
    "DexNetModel": "seal_dexnet",
    "Simplified-Gripper": "collision_primitive",
    "SingleObjectDynamics": DYNAMICS_SINGLE,
}


def _check_kind(kind: str) -> str:
    if kind not in ANALYTIC:
        raise ValueError(f"unknown end-effector kind {kind!r}; valid kinds: {', '.join(KINDS)}")
    return kind


def analytic_stages(kind: str) -> tuple[str, str]:
    """The method's two analytic stages of ``kind`` (``parallel_jaw`` or ``suction``)."""
    return ANALYTIC[_check_kind(kind)]


def analytic_ablation(kind: str) -> tuple[str, str]:
    """(ablation stage, the method stage it replaces) of ``kind``."""
    return ANALYTIC_ABLATION[_check_kind(kind)]


def stored_stages(kind: str, ablations: bool) -> tuple[str, ...]:
    """The stage names a scene file holds for ``kind``: the analytic stages and their ablation
    variant (−1 throughout when ablations are off), ``dynamics``, and ``dynamics_single`` only
    when ``ablations``."""
    names = (*analytic_stages(kind), analytic_ablation(kind)[0], DYNAMICS)
    return (*names, DYNAMICS_SINGLE) if ablations else names


def variant_stages(kind: str) -> dict[str, tuple[str, str, str]]:
    """Table II rows of ``kind`` -> the three stages (analytic, analytic, dynamics) whose
    conjunction is that row's label: ``method`` and each ablation that applies to ``kind``."""
    first, second = analytic_stages(kind)
    ablation, replaces = analytic_ablation(kind)
    swapped = (ablation, second) if replaces == first else (first, ablation)
    name = next(v for v, s in VARIANTS.items() if s == ablation)
    return {"method": (first, second, DYNAMICS), name: (*swapped, DYNAMICS),
            "SingleObjectDynamics": (first, second, DYNAMICS_SINGLE)}


def passed(stages: Mapping[str, np.ndarray], names: tuple[str, ...]) -> np.ndarray:
    """(M,) bool: every stage of ``names`` is 1 in ``stages`` (name -> (M,) int8)."""
    return np.logical_and.reduce([np.asarray(stages[n]) == 1 for n in names])


def label(kind: str, stages: Mapping[str, np.ndarray]) -> np.ndarray:
    """(M,) int8 label: 1 where the method's analytic stages of ``kind`` and ``dynamics`` all
    passed, −1 (unknown) where the analytic stages passed but no trial ran (only in a scene
    whose dynamics were capped, meta ``max_trials``: never "no trial = failure"), else 0."""
    analytic = passed(stages, analytic_stages(kind))
    out = (analytic & (np.asarray(stages[DYNAMICS]) == 1)).astype(np.int8)
    out[analytic & (np.asarray(stages[DYNAMICS]) == -1)] = -1
    return out
