"""Dynamics-trial speed and fast-path label agreement on real piles.

    python benchmarks/bench_dynamics.py [--scenes 6] [--per-scene 40] [--workers 2]
        [--variant NAME=JSON ...] [--suction-approach-check] [--first-scene 6] [--dump PATH]
        [--noise-floor [--noise-shift 1e-6]]

Piles of 20 and 10 objects (alternating) drawn from the built-in library (all three levels mixed)
by ``generate_scene``. Candidates come from :mod:`simmees.generation.analytic.candidates` on a
cloud of
true-mesh surface samples that can see the sky along their normal (a stand-in for the rendered
cloud): parallel-jaw (``fetch``) candidates that pass the analytic collision + closing-region
check, and normal-aligned suction (``suction_15mm``) candidates (with
``--suction-approach-check`` only those whose cup and shaft pass ``check_suction_approach``, as
the pipeline runs them; off by default, so figures stay comparable with earlier runs). Every
candidate runs twice, full fidelity (``DynamicsConfig(fast=False)``) and the fast path; the
script prints trials/s per core
(process CPU time, world builds and warm-ups included) and the label agreement. Scenes run in
``--workers`` processes; the first run also builds V-HACD decompositions (cached afterwards).
``--variant 'NAME={"solver_iterations": 20}'`` (repeatable) also runs the fast path with those
``DynamicsConfig`` overrides on the same candidates and prints its speed and its agreement with
full fidelity; ``"_reverse": true`` in a variant runs its candidates in reverse order (the
script also counts the candidates whose lift is bit-identical to the default fast path's).
``--noise-floor`` also runs full fidelity and the fast path once more on every candidate, its
grasp pose shifted by ``--noise-shift`` (1e-6 m) along a random direction — a perturbation that
should not matter — and prints how often each agrees with itself, and the fast path's agreement
with full fidelity on the trials whose full label the shift leaves unchanged (the trials where
full fidelity's verdict is not decided by chaos). Its runs are not in the trials/s figures.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import trimesh

from simmees.assets.end_effectors import get_end_effector
from simmees.assets.library import ObjectLibrary
from simmees.config import CandidateConfig, DynamicsConfig, SceneConfig
from simmees.generation.analytic.candidates import sample_candidates
from simmees.generation.analytic.collision import check_gripper_collision, check_suction_approach
from simmees.generation.analytic.geometry import SceneGeometry
from simmees.generation.dynamics.trials import simulate_grasps
from simmees.generation.scene import Scene, generate_scene

log = logging.getLogger("bench_dynamics")

GRIPPER, CUP = "fetch", "suction_15mm"


def sky_cloud(scene: Scene, library: ObjectLibrary, rng: np.random.Generator, per_object: int = 600
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface samples of the true meshes whose outward normal ray (world frame) escapes the pile
    and points no lower than 30° below the horizon: (points (M, 3), normals (M, 3), ids (M,))."""
    meshes = scene.instance_meshes(library)
    pts, nrm, ids = [], [], []
    for i, m in enumerate(meshes):
        p, face = trimesh.sample.sample_surface(m, per_object, seed=int(rng.integers(1 << 31)))
        pts.append(p)
        nrm.append(m.face_normals[face])
        ids.append(np.full(len(p), scene.instances[i].instance_id))
    p, n, ids = np.concatenate(pts), np.concatenate(nrm), np.concatenate(ids)
    pile = trimesh.util.concatenate(meshes)
    ok = n[:, 2] > -0.5
    ok[ok] = ~pile.ray.intersects_any(p[ok] + 1e-4 * n[ok], n[ok])
    return p[ok], n[ok], ids[ok]


def shift_poses(poses: np.ndarray, shift: float, rng: np.random.Generator) -> np.ndarray:
    """(N, 4, 4) copies of ``poses`` translated by ``shift`` (m) along a random world direction
    each (uniform on the sphere, from ``rng``): the noise-floor perturbation (the whole planned
    gripper motion moves with its grasp pose)."""
    d = rng.normal(size=(len(poses), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    out = np.array(poses, dtype=np.float64, copy=True)
    out[:, :3, 3] += shift * d
    return out


def _record(r, cpu: float) -> dict:
    """The JSON record of one perturbed run (labels, reasons, lifts, steps, CPU s)."""
    return {"cpu": cpu, "ok": r.success.tolist(), "reason": r.reason.tolist(),
            "lift": r.lift.tolist(), "steps": float(r.steps.mean()) if len(r) else 0.0}


def run_scene(job: tuple) -> dict:
    """One scene: generate, sample candidates, run full + fast trials (and each extra fast
    ``variant``: name -> DynamicsConfig overrides; with a noise ``shift`` > 0 (m) also full
    fidelity and the fast path on the candidates shifted by it, the noise floor); timings and
    verdicts."""
    scene_id, k, per_scene, *rest = job
    variants = rest[0] if rest else {}
    approach_check = bool(rest[1]) if len(rest) > 1 else False
    shift = float(rest[2]) if len(rest) > 2 else 0.0
    lib = ObjectLibrary.builtin()
    rng = np.random.default_rng(scene_id)
    t0 = time.perf_counter()
    scene = generate_scene(lib, scene_id, 0, SceneConfig(min_objects=k, max_objects=k))
    t_scene = time.perf_counter() - t0
    p, n, ids = sky_cloud(scene, lib, rng)
    ccfg = CandidateConfig(suction_points_per_object=8, grasp_points_per_object=16,
                           grasp_rotations=4, grasp_standoffs=2)
    out = {"scene": scene_id, "k": scene.num_instances, "k_drawn": k, "t_scene": t_scene,
           "levels": sorted({i.level for i in scene.instances}), "runs": []}
    half = per_scene // 2
    for name in (GRIPPER, CUP):
        ee = get_end_effector(name)
        cand = sample_candidates(p, n, ids, ee, ccfg, rng)
        if not ee.is_suction:
            geo = SceneGeometry(scene.instance_meshes(lib))
            ok = check_gripper_collision(geo, ee, cand.poses, cand.widths, cand.depths,
                                         target_ids=cand.instance_ids)
            cand = cand.subset(ok)
        elif approach_check:
            geo = SceneGeometry(scene.instance_meshes(lib))
            cand = cand.subset(check_suction_approach(geo, ee, cand.points, cand.normals))
        pick = rng.choice(len(cand), size=min(half, len(cand)), replace=False)
        cand = cand.subset(np.sort(pick))
        kw = dict(target_ids=cand.instance_ids)
        if not ee.is_suction:
            kw.update(widths=cand.widths, depths=cand.depths)
        res = {}
        for fast in (False, True):
            c0 = time.process_time()
            res[fast] = simulate_grasps(scene, lib, ee, cand.poses,
                                        config=DynamicsConfig(fast=fast), **kw)
            res[f"cpu_{fast}"] = time.process_time() - c0
        noise = {}
        if shift > 0:
            # own generator: the candidates and the other runs stay those without the option
            moved = shift_poses(cand.poses, shift, np.random.default_rng((scene_id, len(name))))
            for fast in (False, True):
                c0 = time.process_time()
                r = simulate_grasps(scene, lib, ee, moved, config=DynamicsConfig(fast=fast), **kw)
                noise["fast" if fast else "full"] = _record(r, time.process_time() - c0)
        var = {}
        for vname, over in variants.items():
            over = dict(over)
            # "_reverse": run the candidates in reverse order (an order-independence check)
            o = np.arange(len(cand))[::-1] if over.pop("_reverse", False) else np.arange(len(cand))
            kv = {a: np.asarray(b)[o] for a, b in kw.items()}
            c0 = time.process_time()
            r = simulate_grasps(scene, lib, ee, cand.poses[o],
                                config=DynamicsConfig(fast=True, **over), **kv)
            inv = np.argsort(o)
            r.success, r.reason, r.steps = r.success[inv], r.reason[inv], r.steps[inv]
            var[vname] = {"cpu": time.process_time() - c0, "ok": r.success.tolist(),
                          "reason": r.reason.tolist(), "steps": float(r.steps.mean())
                          if len(cand) else 0.0, "lift": r.lift[inv].tolist()}
        out["runs"].append({"variants": var, "noise": noise,
                            "steps_full": float(res[False].steps.mean()) if len(cand) else 0.0,
                            "steps_fast": float(res[True].steps.mean()) if len(cand) else 0.0,
            "ee": name, "n": len(cand), "cpu_full": res["cpu_False"], "cpu_fast": res["cpu_True"],
            "full": res[False].success.tolist(), "fast": res[True].success.tolist(),
            "fast_lift": res[True].lift.tolist(), "full_lift": res[False].lift.tolist(),
            "full_reason": res[False].reason.tolist(), "fast_reason": res[True].reason.tolist(),
            "frozen": float(res[True].frozen.mean()) if len(cand) else 0.0,
        })
        log.info("scene %d (%d objects) %s: %d candidates done (full %.0f s, fast %.0f s CPU)",
                 scene_id, scene.num_instances, name, len(cand), res["cpu_False"],
                 res["cpu_True"])
    return out


def _pct(a: int, n: int) -> str:
    return f"{a}/{n} = {100.0 * a / max(n, 1):.1f} %"


def noise_report(scenes: list[dict], shift: float) -> None:
    """Print the noise floor of ``scenes`` (run with a shift): per end effector and in all, how
    often full fidelity (and the fast path) agrees with itself under the shift, and the fast
    path's agreement with full fidelity on the trials whose full label the shift keeps."""
    print(f"noise floor (grasp poses shifted {shift:g} m along a random direction):")
    tot = np.zeros(6, int)
    for ee in (GRIPPER, CUP):
        c = np.zeros(6, int)   # full=full', fast=fast', n, fast=full on stable, stable, either
        for sc in scenes:
            for r in sc["runs"]:
                if r["ee"] != ee or not r["n"]:
                    continue
                full, fast = np.array(r["full"]), np.array(r["fast"])
                full_p = np.array(r["noise"]["full"]["ok"])
                fast_p = np.array(r["noise"]["fast"]["ok"])
                stable = full == full_p
                c += [int(stable.sum()), int((fast == fast_p).sum()), len(full),
                      int((fast == full)[stable].sum()), int(stable.sum()),
                      int(((fast == full) | (fast == full_p)).sum())]
                for i in np.flatnonzero(~stable | (fast != fast_p)):
                    log.info("  noise scene %d %s #%d: full %s / shifted %s, fast %s / shifted %s",
                             sc["scene"], ee, i, r["full_reason"][i],
                             r["noise"]["full"]["reason"][i], r["fast_reason"][i],
                             r["noise"]["fast"]["reason"][i])
        tot += c
        print(f"  {ee}: full vs shifted full {_pct(c[0], c[2])}; fast vs shifted fast "
              f"{_pct(c[1], c[2])}; fast vs full where full is stable {_pct(c[3], c[4])}")
    print(f"  all: full vs shifted full {_pct(tot[0], tot[2])}; fast vs shifted fast "
          f"{_pct(tot[1], tot[2])}; fast vs full where full is stable {_pct(tot[3], tot[4])}; "
          f"fast equal to full or to shifted full {_pct(tot[5], tot[2])}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--per-scene", type=int, default=40, help="candidates per scene (half each)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--first-scene", type=int, default=0)
    ap.add_argument("--suction-approach-check", action="store_true",
                    help="keep only suction candidates that pass check_suction_approach (as the "
                         "pipeline does)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=JSON",
                    help='extra fast-path config to time and check against full fidelity, e.g. '
                         '\'iter20={"solver_iterations": 20}\' (repeatable)')
    ap.add_argument("--noise-floor", action="store_true",
                    help="also run full fidelity and the fast path on every candidate shifted "
                         "by --noise-shift along a random direction, and print how often each "
                         "agrees with itself and the fast path's agreement on the trials whose "
                         "full-fidelity label the shift leaves as it is")
    ap.add_argument("--noise-shift", type=float, default=1e-6, metavar="M",
                    help="the noise floor's shift of the grasp poses (m, default 1e-6)")
    ap.add_argument("--dump", metavar="PATH", help="write every scene's per-candidate results "
                    "(labels, reasons, lifts, CPU times) to this JSON file")
    args = ap.parse_args()
    variants = {v.split("=", 1)[0]: json.loads(v.split("=", 1)[1]) for v in args.variant}
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    shift = args.noise_shift if args.noise_floor else 0.0
    jobs = [(args.first_scene + s, 20 if s % 2 == 0 else 10, args.per_scene, variants,
             args.suction_approach_check, shift) for s in range(args.scenes)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        scenes = list(pool.map(run_scene, jobs))
    if args.dump:
        with open(args.dump, "w") as f:
            json.dump(scenes, f)
    stats: dict = {}
    agree = total = 0
    for sc in scenes:
        for r in sc["runs"]:
            for fast in (False, True):
                key = (sc["k_drawn"], r["ee"], fast)
                n0, t_acc = stats.get(key, (0, 0.0))
                stats[key] = (n0 + r["n"], t_acc + r["cpu_fast" if fast else "cpu_full"])
            same = np.array(r["full"]) == np.array(r["fast"])
            agree += int(same.sum())
            total += len(same)
            log.info("scene %d (%d objects, levels %s) %s: %d candidates, full success %d, "
                     "fast success %d, fast froze %.1f objects on average", sc["scene"], sc["k"],
                     sc["levels"], r["ee"], r["n"], sum(r["full"]), sum(r["fast"]), r["frozen"])
            for i in np.flatnonzero(~same):
                log.info("  disagree #%d: full=%s fast=%s", i, r["full_reason"][i],
                         r["fast_reason"][i])
    print("trials/s per core (process CPU time, world builds + warm-up included):")
    for k in sorted({key[0] for key in stats}, reverse=True):
        for fast in (False, True):
            n = sum(stats[key][0] for key in stats if key[0] == k and key[2] == fast)
            t = sum(stats[key][1] for key in stats if key[0] == k and key[2] == fast)
            per = ", ".join(f"{ee} {stats[(k, ee, fast)][0] / stats[(k, ee, fast)][1]:.2f}/s"
                            for ee in (GRIPPER, CUP) if (k, ee, fast) in stats)
            print(f"  {k:2d}-object scenes, {'fast' if fast else 'full'}: {n / t:6.2f} trials/s "
                  f"({n} trials, {t / n * 1000:.0f} ms each; {per})")
    for vname in variants:
        va = vt = 0
        print(f"variant {vname} {variants[vname]}:")
        for k in sorted({key[0] for key in stats}, reverse=True):
            n = t = 0
            per = []
            for ee in (GRIPPER, CUP):
                rs = [r for sc in scenes if sc["k_drawn"] == k for r in sc["runs"]
                      if r["ee"] == ee]
                ne, te = sum(r["n"] for r in rs), sum(r["variants"][vname]["cpu"] for r in rs)
                if ne:
                    per.append(f"{ee} {ne / te:.2f}/s")
                n, t = n + ne, t + te
            print(f"  {k:2d}-object scenes: {n / t:6.2f} trials/s ({t / n * 1000:.0f} ms each; "
                  f"{', '.join(per)})")
        for sc in scenes:
            for r in sc["runs"]:
                v = r["variants"][vname]
                same = np.array(r["full"]) == np.array(v["ok"])
                va, vt = va + int(same.sum()), vt + len(same)
                for i in np.flatnonzero(~same):
                    log.info("  %s scene %d %s #%d: full=%s variant=%s", vname, sc["scene"],
                             r["ee"], i, r["full_reason"][i], v["reason"][i])
        vs = [sum(r["variants"][vname]["ok"][i] == r["fast"][i] for i in range(r["n"]))
              for sc in scenes for r in sc["runs"]]
        same_lift = sum(int(np.sum(np.array(r["variants"][vname]["lift"])
                                   == np.array(r["fast_lift"]))) for sc in scenes
                        for r in sc["runs"])
        print(f"  agreement with full fidelity: {va}/{vt} = {100.0 * va / max(vt, 1):.1f} %; "
              f"with the default fast path: {sum(vs)}/{vt} (bit-identical lift {same_lift}/{vt})")
    for sc in scenes:
        for r in sc["runs"]:
            log.info("scene %d %s mean steps: full %.0f fast %.0f %s", sc["scene"], r["ee"],
                     r["steps_full"], r["steps_fast"],
                     {k: round(v["steps"]) for k, v in r["variants"].items()})
    if args.noise_floor:
        noise_report(scenes, shift)
    print(f"fast-path label agreement: {agree}/{total} = {100.0 * agree / max(total, 1):.1f} % "
          f"over {len(scenes)} scenes; wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
