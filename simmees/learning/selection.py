"""The learned modular choice, calibrated on verdicts: per frame, which end effector to use.

``simmees predict`` picks, per frame, the end effector whose best row has the highest predicted
score. Those scores are each network's calibrated *per-point* probability (graspness /
suctionness), which is not the probability that the row it writes succeeds: a jaw point's
graspness averages over rotations and standoffs, while the row is the one grasp of that point
that passed the cloud check. Here a second calibration is fitted on **verdicts** — the
evaluator's results on a split the networks were not trained on (the validation split) — per
end effector, Platt scaling of the row scores:

    P(success | score s) = sigmoid(a · logit(s) + b)

fitted by maximum likelihood over every scored row of that end effector (its success or
failure as re-simulated), with a weak Gaussian prior pulling (a, b) towards the identity
(1, 0) so that an end effector with few rows or no success keeps a sane mapping. The choice on a
frame is the end effector with the highest calibrated probability of its top row
(:func:`select`). Numpy only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from simmees.eval.submission import list_submission

__all__ = ["fit_calibration", "calibrated", "select"]

#: scores are clipped into (EPS, 1 − EPS) before the logit
EPS = 1e-6


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, np.float64), EPS, 1 - EPS)
    return np.log(p / (1 - p))


def _platt(x: np.ndarray, y: np.ndarray, prior: float, steps: int = 100) -> tuple[float, float]:
    """(a, b) maximising the log-likelihood of y (n,) {0, 1} under sigmoid(a x + b) plus
    −prior/2 · ((a − 1)² + b²): Newton's method on the concave objective, each step halved
    until the objective does not fall (plain Newton overshoots into saturation)."""
    X = np.column_stack([x, np.ones_like(x)])
    w0 = np.array([1.0, 0.0])

    def objective(w: np.ndarray) -> float:
        z = X @ w
        # log sigmoid(z) = −log(1 + e^−z), computed without overflow
        return float(np.sum(y * -np.logaddexp(0, -z) + (1 - y) * -np.logaddexp(0, z))
                     - prior / 2 * np.sum((w - w0) ** 2))

    w = w0.copy()
    f = objective(w)
    for _ in range(steps):
        p = 0.5 * (1 + np.tanh(0.5 * (X @ w)))        # sigmoid, overflow-free
        grad = X.T @ (y - p) - prior * (w - w0)
        hess = -(X.T * (p * (1 - p))) @ X - prior * np.eye(2)
        step = -np.linalg.solve(hess, grad)
        t = 1.0
        while t > 1e-8 and objective(w + t * step) < f:
            t /= 2
        w_new = w + t * step
        f_new = objective(w_new)
        done = abs(f_new - f) < 1e-10
        w, f = w_new, f_new
        if done:
            break
    return float(w[0]), float(w[1])


def fit_calibration(results: dict[str, Any] | str | Path, prior: float = 1.0
                    ) -> dict[str, dict[str, float]]:
    """Per end effector ``{"a", "b", "rows", "successes"}`` from evaluator results (the dict of
    ``simmees evaluate --out`` or its path): every scored row of every frame record."""
    if not isinstance(results, dict):
        results = json.loads(Path(results).read_text())
    rows: dict[str, tuple[list[float], list[bool]]] = {}
    for rec in results.get("frames", []):
        s, ok = rows.setdefault(rec["end_effector"], ([], []))
        n = min(len(rec["scores"]), len(rec["success"]))
        s.extend(float(v) for v in rec["scores"][:n])
        ok.extend(bool(v) for v in rec["success"][:n])
    if not rows:
        raise ValueError("no scored rows in the results: calibrate on `simmees evaluate` output "
                         "of a split with predictions (e.g. --split val)")
    out = {}
    for ee, (s, ok) in sorted(rows.items()):
        a, b = _platt(_logit(np.asarray(s)), np.asarray(ok, np.float64), prior)
        out[ee] = {"a": a, "b": b, "rows": len(s), "successes": int(sum(ok))}
    return out


def calibrated(score: float, cal: dict[str, float] | None) -> float:
    """P(success) of a row with ``score`` under one end effector's calibration (identity when
    ``cal`` is None)."""
    if cal is None:
        return float(score)
    z = cal["a"] * float(_logit(np.asarray(score))) + cal["b"]
    return 0.5 * (1 + math.tanh(0.5 * z))


def select(submission: str | Path, calibration: dict[str, dict[str, float]]
           ) -> dict[str, str]:
    """``{"<scene>/<frame>": end_effector}``: per frame of ``submission``, the end effector
    whose top row has the highest calibrated probability (an end effector without rows on a
    frame counts −1 there; one without a calibration keeps its raw scores)."""
    best: dict[str, tuple[float, str]] = {}
    for ee, frames in list_submission(submission).items():
        for (scene, frame), path in frames.items():
            rows = np.load(path)
            # a frame with no row still gets a choice (as ``predict`` writes it): −1 loses
            p = calibrated(float(rows[:, 0].max()), calibration.get(ee)) if len(rows) else -1.0
            key = f"{scene}/{frame}"
            if key not in best or p > best[key][0]:
                best[key] = (p, ee)
    return {k: v[1] for k, v in sorted(best.items())}
