"""Per-scene, per-stage random generators.

Every random draw of a scene comes from ``scene_rng(seed, scene_id, stage)``: a generator seeded by
(base seed, scene id, stage), so a scene is identical whatever the worker order, the machine, or
how many draws an earlier stage made (changing the frame count does not move the candidates).
"""

from __future__ import annotations

import numpy as np

__all__ = ["STAGES", "scene_rng"]

#: stage name -> spawn-key component; append new stages, never reorder
STAGES: dict[str, int] = {
    "scene": 0,
    "frames": 1,
    "candidates": 2,
    "dynamics": 3,
    "ablations": 4,
    "eval": 5,
}


def scene_rng(seed: int, scene_id: int, stage: str = "scene") -> np.random.Generator:
    """The generator for one stage of one scene (PCG64 from ``SeedSequence``)."""
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}; valid stages: {', '.join(STAGES)}")
    if seed < 0 or scene_id < 0:
        raise ValueError(f"seed and scene id must be >= 0, got seed={seed}, scene_id={scene_id}")
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(int(scene_id), STAGES[stage]))
    return np.random.Generator(np.random.PCG64(ss))
