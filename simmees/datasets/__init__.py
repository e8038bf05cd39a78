"""torch-side access to simmees datasets (no simulator import: h5py, numpy, scipy, torch).

- :class:`SimGraspDataset` — point cloud + parallel-jaw grasps (``fetch``, ``robotiq_2f140``)
- :class:`SimSuctionDataset` — point cloud + suction labels (``suction_15mm``, ``suction_25mm``)
- :class:`SimMEESDataset` — point cloud + the labels of all four end effectors
- :class:`SimMEESFrames` — the raw frames (RGB-D, masks, boxes, camera)
- :func:`collate` / :func:`collate_pad` — batching of the ragged label arrays
- :mod:`~simmees.datasets.transforms` — augmentations that move points and grasps together
- :func:`make_splits` — train / val / test_seen / test_similar / test_novel scene splits

See docs/datasets.md.
"""

from simmees.datasets.base import DatasetNotFoundError, SceneFrameDataset
from simmees.datasets.collate import collate, collate_pad
from simmees.datasets.frames import SimMEESFrames
from simmees.datasets.grasp import GRIPPERS, SimGraspDataset
from simmees.datasets.splits import make_splits
from simmees.datasets.suction import CUP_RADIUS, CUPS, SimMEESDataset, SimSuctionDataset

__all__ = [
    "CUPS",
    "CUP_RADIUS",
    "GRIPPERS",
    "DatasetNotFoundError",
    "SceneFrameDataset",
    "SimGraspDataset",
    "SimMEESDataset",
    "SimMEESFrames",
    "SimSuctionDataset",
    "collate",
    "collate_pad",
    "make_splits",
]
