"""Metrics from per-frame verdict lists (docs/evaluation.md).

A *frame record* (one per frame and end effector, JSON-able, written by the evaluator) holds at
least ``scene``, ``frame``, ``end_effector``, ``split``, ``success`` (list of bool, best score
first, ≤ 50), ``levels`` (difficulty level of each prediction's assigned object, 0 = none),
``visible_levels`` (levels of the objects visible in the frame) and ``scores``.

Per frame: P@k = successes among the top k / k for k = 1..K (dividing by k even when fewer than
k were predicted, graspnetAPI's rule), AP = mean over k of P@k, success@1 = the top prediction
succeeded. ``ap_ceiling`` is the AP the same number of predictions would get if all succeeded
(mean_k min(k, n)/k); ``ap_norm`` = Σ AP / Σ ceiling, the share of the achievable AP a method got
— the fair figure for the oracle, whose frames often hold fewer than K positives;
``success_at_1_answered`` is success@1 over the frames with at least one prediction.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable

import numpy as np

__all__ = ["p_at_k", "frame_scores", "summarize", "per_level", "modular", "summarize_all"]


def p_at_k(success: Iterable[bool], k_max: int = 50) -> np.ndarray:
    """(k_max,) float64 P@k for k = 1..k_max of a ranked list of verdicts (best first)."""
    s = np.zeros(k_max)
    v = np.asarray(list(success), dtype=np.float64)[:k_max]
    s[: len(v)] = v
    return np.cumsum(s) / np.arange(1, k_max + 1)


def frame_scores(success: Iterable[bool], k_max: int = 50) -> dict[str, float]:
    """``ap``, ``success_at_1``, ``ap_ceiling``, ``n`` of one frame."""
    s = list(success)
    n = min(len(s), k_max)
    ks = np.arange(1, k_max + 1)
    return {"ap": float(p_at_k(s, k_max).mean()), "success_at_1": float(bool(s and s[0])),
            "ap_ceiling": float((np.minimum(ks, n) / ks).mean()), "n": n}


def summarize(records: list[dict], k_max: int = 50) -> dict:
    """Mean AP, success@1, P@k (k_max,), ap_norm and counts over frame records."""
    if not records:
        return {"frames": 0, "ap": 0.0, "success_at_1": 0.0, "ap_norm": 0.0,
                "p_at_k": [0.0] * k_max, "predictions": 0, "successes": 0, "precision": 0.0,
                "answered": 0, "success_at_1_answered": 0.0}
    pk = np.mean([p_at_k(r["success"], k_max) for r in records], axis=0)
    fs = [frame_scores(r["success"], k_max) for r in records]
    ceiling = sum(f["ap_ceiling"] for f in fs)
    answered = [f["success_at_1"] for f in fs if f["n"]]
    preds = sum(len(r["success"]) for r in records)
    succ = sum(int(np.sum(r["success"])) for r in records)
    return {
        "frames": len(records),
        "ap": float(np.mean([f["ap"] for f in fs])),
        "success_at_1": float(np.mean([f["success_at_1"] for f in fs])),
        "ap_norm": float(sum(f["ap"] for f in fs) / ceiling) if ceiling else 0.0,
        "p_at_k": [round(float(x), 6) for x in pk],
        "predictions": preds, "successes": succ,
        "precision": succ / preds if preds else 0.0,
        "answered": len(answered),
        "success_at_1_answered": float(np.mean(answered)) if answered else 0.0,
    }


def per_level(records: list[dict], k_max: int = 50) -> dict[str, dict]:
    """Scores per difficulty level L of the grasped object: each frame's ranked list restricted
    to the predictions assigned to level-L objects, over the frames where a level-L object is
    visible."""
    out = {}
    for level in (1, 2, 3):
        sub = []
        for r in records:
            if level not in r.get("visible_levels", []):
                continue
            keep = [s for s, lv in zip(r["success"], r["levels"], strict=True) if lv == level]
            sub.append({"success": keep})
        out[str(level)] = summarize(sub, k_max)
    return out


def _frame_key(r: dict) -> tuple[int, int]:
    return int(r["scene"]), int(r["frame"])


def modular(records: list[dict], selection: dict[str, str] | None = None) -> dict:
    """The modular end-effector system over frames predicted by ≥ 2 end effectors.

    Per frame it picks the end effector whose best (first) prediction has the highest score —
    or ``selection["<scene>/<frame>"]`` when given — and scores that end effector's list. The
    oracle selection picks, per frame, the end effector with the best success@1 (then AP): the
    upper bound of any selector. Each single end effector is scored on the same frames.
    """
    by_frame: dict[tuple[int, int], dict[str, dict]] = defaultdict(dict)
    for r in records:
        by_frame[_frame_key(r)][r["end_effector"]] = r
    frames = {k: v for k, v in by_frame.items() if len(v) >= 2}
    if not frames:
        return {"frames": 0}
    ees = sorted({e for v in frames.values() for e in v})
    chosen, oracle, counts = [], [], dict.fromkeys(ees, 0)
    for key in sorted(frames):
        v = frames[key]
        pick = None
        if selection is not None:
            pick = selection.get(f"{key[0]}/{key[1]}")
        if pick not in v:
            pick = max(sorted(v), key=lambda e: v[e]["scores"][0] if v[e]["scores"] else -np.inf)
        counts[pick] += 1
        chosen.append(v[pick])
        best = max(sorted(v), key=lambda e: (frame_scores(v[e]["success"])["success_at_1"],
                                             frame_scores(v[e]["success"])["ap"]))
        oracle.append(v[best])
    single = {e: summarize([v[e] for v in frames.values() if e in v]) for e in ees}
    keep = ("frames", "ap", "success_at_1")
    return {
        "frames": len(frames),
        "selector": "selection file" if selection is not None else "max score",
        "selected": {k: summarize(chosen)[k] for k in keep},
        "oracle": {k: summarize(oracle)[k] for k in keep},
        "single": {e: {k: s[k] for k in keep} for e, s in single.items()},
        "choices": counts,
    }


def summarize_all(records: list[dict], selection: dict[str, str] | None = None) -> dict:
    """Everything the leaderboard shows: per end effector, per (end effector, split), per
    (end effector, level), and the modular system."""
    by_ee: dict[str, list[dict]] = defaultdict(list)
    for r in records:
        by_ee[r["end_effector"]].append(r)
    out: dict = {"per_end_effector": {}, "per_split": {}, "per_level": {}}
    for ee, recs in sorted(by_ee.items()):
        out["per_end_effector"][ee] = summarize(recs)
        splits: dict[str, list[dict]] = defaultdict(list)
        for r in recs:
            splits[r["split"]].append(r)
        out["per_split"][ee] = {s: summarize(v) for s, v in sorted(splits.items())}
        out["per_level"][ee] = per_level(recs)
    out["modular"] = modular(records, selection)
    return out
