"""How far the simulator's collision shapes are from the true meshes (docs/objects.md).

    SIMMEES_CACHE=/tmp/real-cache python benchmarks/decomposition_fullness.py [per_cat] [out.json]

For the first ``per_cat`` objects of every category of the built-in library (default 1) that
get a decomposition (closed, concave, not made of exact pieces), V-HACD alone (the previous
collision shapes, :func:`simmees.assets.decomposition.run_vhacd`) is compared with the current
choice (:func:`~simmees.assets.decomposition.tight_pieces`): the mean thickness each adds
outside the true surface and misses inside it (:func:`~simmees.assets.decomposition.
shape_error`, mm), the union's volume over the mesh's, the piece count and the CPU seconds of
making it. Logs quantiles and the worst objects; writes every row to ``out.json`` when given.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections import defaultdict

import numpy as np

from simmees.assets import ObjectLibrary
from simmees.assets import decomposition as D

log = logging.getLogger("decomposition_fullness")


def _measure(mesh, fn) -> dict:
    t0 = time.process_time()
    pieces = fn(mesh)
    cpu = time.process_time() - t0
    added, missed = D.shape_error(mesh, pieces)
    ratio = 1.0 + (added - missed) * 0.5 * mesh.area / mesh.volume
    return {"pieces": len(pieces), "fullness": ratio, "added_mm": 1e3 * added,
            "missed_mm": 1e3 * missed, "cpu_s": cpu}


def main(per_category: int = 1, out: str | None = None) -> None:
    lib = ObjectLibrary.builtin()
    by_cat: dict[str, list] = defaultdict(list)
    for a in lib:
        if len(by_cat[a.category]) >= per_category or a.pieces_factory is not None:
            continue
        m = a.mesh
        if not m.is_volume or m.volume / m.convex_hull.volume > D.CONVEX_RATIO:
            continue                                    # stored as its hull either way
        by_cat[a.category].append(a)
    rows = []
    for cat in sorted(by_cat):
        for a in by_cat[cat]:
            row = {"name": a.name, "category": cat, "watertight": bool(a.mesh.is_volume),
                   "vhacd": _measure(a.mesh, D.run_vhacd),
                   "now": _measure(a.mesh, D.tight_pieces)}
            rows.append(row)
            v, n = row["vhacd"], row["now"]
            log.info("%-24s vhacd %5.2f x +%4.1f -%4.1f mm %3d pcs %4.1f s | now %5.2f x +%4.1f "
                     "-%4.1f mm %3d pcs %4.1f s", a.name, v["fullness"], v["added_mm"],
                     v["missed_mm"], v["pieces"], v["cpu_s"], n["fullness"], n["added_mm"],
                     n["missed_mm"], n["pieces"], n["cpu_s"])
    for key in ("vhacd", "now"):
        f = np.array([r[key]["fullness"] for r in rows])
        e = np.array([r[key]["added_mm"] for r in rows])
        m = np.array([r[key]["missed_mm"] for r in rows])
        log.info("%s: %d objects; volume ratio p50/p90/max %.2f %.2f %.2f; added mm p50/p90/max "
                 "%.1f %.1f %.1f (> 2 mm: %d); missed mm p50/p90/max %.1f %.1f %.1f (> 2 mm: %d);"
                 " pieces mean %.1f max %d; cpu %.0f s", key, len(rows),
                 *np.percentile(f, [50, 90, 100]), *np.percentile(e, [50, 90, 100]),
                 int(np.sum(e > 2)), *np.percentile(m, [50, 90, 100]), int(np.sum(m > 2)),
                 np.mean([r[key]["pieces"] for r in rows]),
                 max(r[key]["pieces"] for r in rows), sum(r[key]["cpu_s"] for r in rows))
    for r in sorted(rows, key=lambda r: -r["now"]["added_mm"])[:10]:
        log.info("worst now: %s", r)
    if out:
        with open(out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1, sys.argv[2] if len(sys.argv) > 2 else None)
