"""Why the paper-faithful Fetch trials fail here (docs/reproduction.md, "The faithful run").

    python benchmarks/faithful_jaw_masses.py /tmp/faithful/f0/data [densities]

(``densities``: only the uniform-density floor-drop settings, the slow-closing and the
averaged-friction ones; ``causes``: only 50 kg/m³, slow closing and averaged friction, beside
the run's own verdicts on the same candidates.)

On a faithful ablation run's data (``simmees ablation --faithful``), the first 6 Sim-Grasp
candidates (analytic passes) of scenes 1-10 are re-run:

* with the floor-drop trial and the uniform density of the jaw trials set to 50 (the authors'),
  200, 600 (the faithful study's, :data:`~simmees.studies.ablation.FAITHFUL_JAW_DENSITY`) and
  1000 kg/m³ (``jaw_mass_scale`` = density / the run's 100 kg/m³);
* at 600 kg/m³ with the fingers closing at 0.02 m/s instead of ``FINGER_SPEED`` (0.1 m/s): a
  measurement only, the module constants are patched for that setting;
* at 600 kg/m³ with every object's mu replaced by (mu + 1) / 2 (PhysX's default friction
  combine, the average, against the fingers' mu = 1; Bullet multiplies);
* with the default calibrated masses, once with the default lift + shake trial and once with
  the floor drop, each in clutter and with the target alone (``mode="single"``).

Logs the reason counts per setting and the per-bin breakdown of the calibrated runs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from simmees import stages
from simmees.assets.library import load_library
from simmees.datasets.format import read_scene, scene_filename
from simmees.generation.dynamics.trials import simulate_grasps
from simmees.generation.scene import Scene
from simmees.generation.scene.world import object_mass
from simmees.studies.ablation import ablation_config, failure_breakdown, faithful_config

log = logging.getLogger("faithful_jaw_masses")


@contextlib.contextmanager
def finger_speed(speed: float | None):
    """The jaws close at ``speed`` (m/s per finger) inside the block (None: unchanged)."""
    from simmees.generation.dynamics import gripper_body, scripts

    if speed is None:
        yield
        return
    old = gripper_body.FINGER_SPEED, gripper_body.GripperBody.close.__defaults__
    gripper_body.FINGER_SPEED = scripts.FINGER_SPEED = speed
    gripper_body.GripperBody.close.__defaults__ = (speed,)
    try:
        yield
    finally:
        gripper_body.FINGER_SPEED = scripts.FINGER_SPEED = old[0]
        gripper_body.GripperBody.close.__defaults__ = old[1]


def run(data: Path, cfg, calibrated: bool, per_scene: int = 6, averaged_mu: bool = False
        ) -> tuple[list, list, list]:
    """(masses, mus, reasons) of the re-run trials. ``averaged_mu``: every object's mu becomes
    (mu + 1) / 2, what PhysX's default friction combine (the average) gives against the
    fingers' mu = 1, where Bullet multiplies (mu x 1); object-object contacts change too."""
    lib = load_library("builtin")
    masses, mus, reasons = [], [], []
    for sid in range(1, 11):
        path = data / "scenes" / scene_filename(sid)
        if not path.exists():
            continue
        rec = read_scene(path, frames=False)
        er = rec.end_effectors["fetch"]
        c = er.candidates
        ok = np.flatnonzero(stages.passed(er.stages, stages.analytic_stages(er.kind)))[:per_scene]
        if not len(ok):
            continue
        scene = Scene.from_record(rec)
        if calibrated:                   # the default mass model on the same settled poses
            for inst in scene.instances:
                inst.mass = object_mass(lib[inst.object_id], inst.scale, "calibrated")
        if averaged_mu:
            for inst in scene.instances:
                inst.friction = (inst.friction + 1.0) / 2.0
        r = simulate_grasps(scene, lib, "fetch", c["poses"][ok], widths=c["widths"][ok],
                            depths=c["depths"][ok], target_ids=c["instance_ids"][ok], config=cfg)
        for i, why in zip(c["instance_ids"][ok], r.reason, strict=True):
            inst = scene.instance(int(i))
            masses.append(inst.mass * cfg.jaw_mass_scale)   # the mass the jaws met
            mus.append((2 * inst.friction - 1) if averaged_mu else inst.friction)
            reasons.append(str(why))
    return masses, mus, reasons


def stored(data: Path, per_scene: int = 6) -> list[str]:
    """The run's own clutter verdicts on the candidates :func:`run` re-runs."""
    reasons = []
    for sid in range(1, 11):
        path = data / "scenes" / scene_filename(sid)
        if not path.exists():
            continue
        er = read_scene(path, frames=False).end_effectors["fetch"]
        ok = np.flatnonzero(stages.passed(er.stages, stages.analytic_stages(er.kind)))[:per_scene]
        reasons += np.asarray(er.dynamics["reason"]).astype(str)[ok].tolist()
    return reasons


def main(data: Path, only_densities: bool = False, causes: bool = False) -> None:
    faithful = faithful_config(ablation_config()).dynamics
    out = {}
    settings = [(f"floor drop, uniform {100 * s:g} kg/m³",
                 dataclasses.replace(faithful, jaw_mass_scale=s), False, None)
                for s in (0.5, 2.0, 6.0, 10.0)]
    settings.append(("floor drop, uniform 600 kg/m³, fingers at 0.02 m/s",
                     dataclasses.replace(faithful, jaw_mass_scale=6.0), False, 0.02))
    settings.append(("floor drop, uniform 600 kg/m³, mu averaged with the fingers'",
                     dataclasses.replace(faithful, jaw_mass_scale=6.0), False, "avg"))
    if causes:
        log.info("the run's own verdicts: %s", dict(Counter(stored(data))))
        settings = [x for x in settings if "50 kg" in x[0] or "600 kg/m³," in x[0]]
    elif not only_densities:
        settings += [("lift + shake, calibrated", ablation_config().dynamics, True, None),
                     ("floor drop, calibrated",
                      dataclasses.replace(faithful, jaw_mass_scale=1.0), True, None)]
        settings += [(f"{name}, single object", dataclasses.replace(cfg, mode="single"), cal,
                      None) for name, cfg, cal, _ in settings[-1:-3:-1]]
    for name, cfg, calibrated, speed in settings:
        with finger_speed(speed if isinstance(speed, float) else None):
            m, mu, r = run(data, cfg, calibrated, averaged_mu=speed == "avg")
        out[name] = {"reasons": dict(Counter(r)),
                     "bins": failure_breakdown(np.array(m), np.array(mu), np.array(r))}
        log.info("%s: %s", name, out[name]["reasons"])
    log.info("%s", json.dumps(out, indent=1))


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    mode = sys.argv[2] if len(sys.argv) > 2 else ""
    main(Path(sys.argv[1]), mode == "densities", mode == "causes")
