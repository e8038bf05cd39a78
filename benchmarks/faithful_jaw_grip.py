"""How the faithful Fetch trials hold their target when the floor starts to drop
(docs/reproduction.md, "Why they are dropped").

    python benchmarks/faithful_jaw_grip.py DATA [--per-scene 3] [--mode clutter|single]
                                           [--keep dropped,success] [--json OUT]

On a faithful ablation run's data (``simmees ablation --faithful``, ``DATA`` = its ``data``
folder), the first ``--per-scene`` Sim-Grasp analytic passes of every scene whose stored trial
verdict is one of ``--keep`` are rerun with the faithful configuration (the run's own, so the
verdicts reproduce: printed). At the first step of the floor drop — after the jaws stalled and
the target had 0.05 s under its weight — it reads each finger's summed contact normal force on
the target and the fingers' joint speed, prints them per trial and then, per verdict, how many
trials have both fingers pressing >= 45 N (the Fetch's limit is 60 N), a finger pressing < 5 N,
and the fingers still closing faster than 2 cm/s.

A measurement script: it wraps ``TrialContext.step`` and ``TrialContext.begin`` to read the
contacts, which changes nothing in the trial.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pybullet as pb

from simmees import stages
from simmees.assets.library import load_library
from simmees.datasets.format import read_scene
from simmees.generation.dynamics import context
from simmees.generation.dynamics.trials import simulate_grasps
from simmees.generation.scene import Scene
from simmees.studies.ablation import ablation_config, faithful_config

#: both fingers press at least this (N) in a squeeze; a finger below WEAK hardly touches
SQUEEZE, WEAK, MOVING = 45.0, 5.0, 0.02


class _Probe:
    """Per-step finger forces on the trial's target, the fingers' speed and the ground height."""

    def __init__(self) -> None:
        self.body: int | None = None
        self.rows: list[tuple[float, float, float, float]] = []
        step, begin = context.TrialContext.step, context.TrialContext.begin
        probe = self

        def stepped(ctx: context.TrialContext, n: int = 1) -> None:
            step(ctx, n)
            if probe.body is None:
                return
            g = ctx.gripper
            force = [sum(c[9] for c in pb.getContactPoints(g.body, probe.body, linkIndexA=link,
                                                          physicsClientId=ctx.c))
                     for link in g.fingers[:2]]
            ground = pb.getBasePositionAndOrientation(ctx.world.ground,
                                                      physicsClientId=ctx.c)[0][2]
            probe.rows.append((force[0], force[1], g.finger_speed(), ground))

        def began(ctx: context.TrialContext, target: int, *a, **k):
            probe.body = ctx.world.bodies.get(target, target)
            probe.rows = []
            return begin(ctx, target, *a, **k)

        context.TrialContext.step = stepped
        context.TrialContext.begin = began

    def at_floor_drop(self) -> tuple[float, float, float] | None:
        """(left N, right N, finger speed m/s) at the first step the ground has moved down."""
        if not self.rows:
            return None
        z = np.array([r[3] for r in self.rows])
        moved = np.flatnonzero(z < z[0] - 1e-4)
        return None if not len(moved) else self.rows[moved[0]][:3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("--per-scene", type=int, default=3)
    ap.add_argument("--mode", default="clutter", choices=("clutter", "single"))
    ap.add_argument("--keep", default="dropped,success")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    keep = set(args.keep.split(","))
    probe = _Probe()
    lib = load_library("builtin")
    cfg = faithful_config(ablation_config()).dynamics
    out = []
    for path in sorted((args.data / "scenes").glob("*.h5")):
        rec = read_scene(path, frames=False)
        er = rec.end_effectors["fetch"]
        c = er.candidates
        stored = np.asarray(er.dynamics["reason"]).astype(str)
        ok = [int(i) for i in np.flatnonzero(stages.passed(er.stages,
                                                           stages.analytic_stages(er.kind)))
              if stored[i] in keep][:args.per_scene]
        scene = Scene.from_record(rec)
        for i in ok:  # one trial at a time, so the probe sees one target
            r = simulate_grasps(scene, lib, "fetch", c["poses"][[i]], widths=c["widths"][[i]],
                                depths=c["depths"][[i]], target_ids=c["instance_ids"][[i]],
                                config=cfg, mode=args.mode)
            at = probe.at_floor_drop()
            if at is None:
                continue
            inst = scene.instance(int(c["instance_ids"][i]))
            row = dict(scene=int(rec.scene_id),
                       candidate=i, name=inst.name, stored=stored[i], reason=str(r.reason[0]),
                       mass=inst.mass * cfg.jaw_mass_scale, mu=inst.friction,
                       force=[float(at[0]), float(at[1])], speed=float(at[2]))
            out.append(row)
            print(f"{path.stem} {i:5d} {inst.name:20s} {row['reason']:8s} (stored "
                  f"{row['stored']}) {row['mass']:.3f} kg, mu {inst.friction:.2f}: fingers "
                  f"{at[0]:.0f} / {at[1]:.0f} N, {at[2]:.3f} m/s", flush=True)
    print(f"verdicts reproduced: {sum(r['reason'] == r['stored'] for r in out)} of {len(out)}")
    for reason, n in Counter(r["reason"] for r in out).most_common():
        rows = [r for r in out if r["reason"] == reason]
        print(f"{reason}: {n} trials; both fingers >= {SQUEEZE:g} N: "
              f"{sum(min(r['force']) >= SQUEEZE for r in rows)}, a finger < {WEAK:g} N: "
              f"{sum(min(r['force']) < WEAK for r in rows)}, fingers closing > {MOVING:g} m/s: "
              f"{sum(r['speed'] > MOVING for r in rows)}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
