"""Small pre-trained checkpoints shipped in the package (``simmees/learning/checkpoints/``): one
``<end_effector>.pt`` per end effector, written by ``simmees train`` on the 60-scene dataset of
``examples/configs/baselines.toml`` (the command block of docs/baselines.md, then
``cp runs/<ee>/model.pt simmees/learning/checkpoints/<ee>.pt``). ``simmees demo`` scores them as
its ``learned`` row."""

from __future__ import annotations

from pathlib import Path

__all__ = ["PRETRAINED_DIR", "pretrained_checkpoints"]

PRETRAINED_DIR = Path(__file__).with_name("checkpoints")


def pretrained_checkpoints(folder: str | Path | None = None) -> list[Path]:
    """The shipped checkpoints (``*.pt`` in ``folder``, default :data:`PRETRAINED_DIR`), sorted
    by name; empty when none ships."""
    d = Path(folder) if folder is not None else PRETRAINED_DIR
    return sorted(d.glob("*.pt")) if d.is_dir() else []
