"""Evaluation by re-simulation (docs/evaluation.md): submissions, the per-frame protocol, the
judge (the generation checks themselves), metrics, the driver, baselines and the leaderboard.

Import the submodules directly, e.g. ``from simmees.eval.evaluate import evaluate``; this package
imports nothing heavy at import time.
"""

__all__ = ["submission", "protocol", "judge", "metrics", "evaluate", "baselines", "leaderboard"]
