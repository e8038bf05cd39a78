"""``simmees predict``: trained checkpoints -> a submission (docs/evaluation.md) and the learned
per-frame end-effector choice.

Per frame of the split and per checkpoint: the cloud of the dataset (default crop, ``points``
points, by default the checkpoint's training ``points``), its input features (the checkpoint's
``features`` version, :mod:`simmees.learning.features`), the network's score per point (sigmoid
of the logit less log ``pos_weight``: the
training's positive weight w makes the logit log(w p / (1 − p)), so this is a probability
calibrated alike for every end effector), the object points (world z above
``GROUND_Z``) by descending score after a greedy ``nms`` m non-maximum suppression, at most
``per_frame`` of them, decoded to rows in the camera frame:

- suction: contact = the point, direction = its outward normal: features version 2 the PCA
  normal over the cup's lip radius (the seal needs that patch flat), version 1 the cloud's
  normal (both face the camera, as the visible surface's outward normals do). With
  ``cloud_check`` (default) a contact must also pass
  :class:`~simmees.learning.seal_check.DepthSealCheck` on the frame's depth image (the dataset's
  approach and spider-web seal checks, cast on the seen surface); points are looked at in
  descending score, at most ``POINTS_PER_ROW`` × ``per_frame`` of them, and one that fails gives
  no row;
- parallel jaws: approach x = −the PCA normal over 1.5 cm (version 2: the stored candidates
  approach along −the Darboux normal of that radius) or the predicted view direction (version
  1), closing axis y = the predicted
  rotation class's centre angle from y0 = normalise((−x_y, x_x, 0)) (the convention of
  :mod:`simmees.datasets.dense`), origin = the point (the candidates' origin is their surface
  point), depth = the predicted depth class's centre, width = the gripper's largest opening (what
  every stored candidate uses). With ``cloud_check`` (default) a point's grasp must also pass
  :class:`~simmees.learning.cloud_check.CloudGraspCheck` on the frame's observed cloud (no
  observed point inside the gripper, none below the ground, points between the pads): the
  point's ``ROTATIONS_TRIED`` (6) most likely rotation classes are tried, each at the predicted
  depth class and one shallower, the first that passes is its row, and a point with none gives
  no row (the suppression and the ``per_frame`` limit count the rows kept). GraspNet-baseline
  filters its network's grasps the same way; a single view cannot see what hides behind the
  surface, so a row that passes may still collide.

``OUT/selection.json`` maps ``"<scene>/<frame>"`` to the end effector whose best row has the
highest predicted score (the learned modular choice; ``simmees evaluate --selection``).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree

from simmees._io import write_json_atomic
from simmees.config import config_from_manifest
from simmees.datasets import CUPS, collate
from simmees.datasets.dense import FINGER_DEPTH, MAX_WIDTH, view_directions
from simmees.eval.submission import row_width, write_frame
from simmees.learning.cloud_check import GROUND_Z, CloudGraspCheck
from simmees.learning.features import PCA_NORMAL_COLUMNS, RADII, local_shape_features
from simmees.learning.models import point_features
from simmees.learning.seal_check import DepthSealCheck
from simmees.learning.train import load_checkpoint, make_dataset, resolve_device

__all__ = ["GROUND_Z", "nms_order", "decode_grasps", "predict"]

log = logging.getLogger(__name__)
#: parallel jaws: points of the cloud the grasps are checked against (:class:`CloudGraspCheck`)
CHECK_POINTS = 16384


def nms_order(points: np.ndarray, scores: np.ndarray, radius: float, limit: int) -> np.ndarray:
    """Indices of at most ``limit`` points by descending score, each farther than ``radius``
    from every earlier one (greedy non-maximum suppression)."""
    if len(points) == 0:
        return np.zeros(0, np.int64)
    order = np.argsort(-scores, kind="stable")
    tree = cKDTree(points)
    dead = np.zeros(len(points), bool)
    keep: list[int] = []
    for i in order:
        if dead[i]:
            continue
        keep.append(int(i))
        if len(keep) == limit:
            break
        dead[tree.query_ball_point(points[i], radius)] = True
    return np.asarray(keep, np.int64)


def decode_grasps(points: np.ndarray, view: np.ndarray, rotation: np.ndarray,
                  depth: np.ndarray, views: int, rotations: int, depths: int,
                  finger_depth: float, approach: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(poses (n, 4, 4) T_camera_grasp, depths (n,) m) from class indices (n,) at ``points``
    (n, 3) camera frame (module docstring); ``approach`` (n, 3) unit, when given, replaces the
    view class's direction (features version 2: −the PCA normal, as the candidates approach)."""
    if approach is not None:
        x = np.asarray(approach, np.float64)
        x = x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)
    else:
        x = view_directions(views)[view].astype(np.float64)
    y0 = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=1)
    n0 = np.linalg.norm(y0, axis=1, keepdims=True)
    y0 = np.where(n0 > 1e-9, y0 / np.maximum(n0, 1e-12), np.array([0.0, 1.0, 0.0]))
    z0 = np.cross(x, y0)
    theta = (rotation + 0.5) * math.pi / rotations
    y = np.cos(theta)[:, None] * y0 + np.sin(theta)[:, None] * z0
    poses = np.tile(np.eye(4), (len(points), 1, 1))
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = x, y, np.cross(x, y)
    poses[:, :3, 3] = points
    return poses, (depth + 0.5) * finger_depth / depths


def _rows(name: str, model: Any, ckpt: dict[str, Any], sample: dict[str, Any],
          device: torch.device, per_frame: int, nms: float, seed: int = 0,
          normal_radius: float = 0.015,
          check: CloudGraspCheck | DepthSealCheck | None = None) -> np.ndarray:
    pts, nrm = sample["points"].astype(np.float64), sample["normals"].astype(np.float64)
    version = int(ckpt.get("features", 1))
    if version == 2:
        f = local_shape_features(pts, nrm, sample["colors"], sample["cam_pose"],
                                 np.random.default_rng(seed))
        x = torch.from_numpy(f)[None].to(device)
        # the PCA normal at the radius nearest ``normal_radius`` (:func:`normal_radius`)
        # replaces the cloud's normal
        j = int(np.argmin([abs(q - normal_radius) for q in RADII]))
        nrm = f[:, PCA_NORMAL_COLUMNS[j]].astype(np.float64)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    else:
        b = collate([sample])
        x = point_features(b["points"].to(device), b["normals"].to(device),
                           b["colors"].to(device), b["cam_pose"].to(device))
    with torch.no_grad():
        logits, feats = model(x)
    # BCE with the positives weighted w learns logit = log(w p / (1 - p)): subtracting log w
    # gives a calibrated probability, comparable across end effectors (the modular choice)
    shift = math.log(float(ckpt.get("pos_weight", 1.0)))
    score = torch.sigmoid(logits[0] - shift).cpu().numpy().astype(np.float64)
    cam = sample["cam_pose"].astype(np.float64)
    off = np.flatnonzero(pts @ cam[2, :3] + cam[2, 3] > GROUND_Z)
    if name in CUPS:
        if isinstance(check, DepthSealCheck):
            keep = _sealed_contacts(pts, nrm, score, off, check, per_frame, nms)
        else:
            keep = off[nms_order(pts[off], score[off], nms, per_frame)]
        return np.column_stack([score[keep], nrm[keep], pts[keep], np.zeros(len(keep))])
    d = ckpt["dense"]
    from simmees.assets.end_effectors import get_end_effector  # trimesh: only when predicting

    spec = get_end_effector(name).spec
    if check is None:
        keep = off[nms_order(pts[off], score[off], nms, per_frame)]
        with torch.no_grad():
            cls = {k: v.argmax(-1).cpu().numpy()
                   for k, v in model.classify(feats[0, keep]).items()}
        poses, depth = decode_grasps(pts[keep], cls["view"], cls["rotation"], cls["depth"],
                                     d["views"], d["rotations"], d["depths"], FINGER_DEPTH[name],
                                     approach=-nrm[keep] if version == 2 else None)
    else:
        keep, poses, depth = _checked_grasps(model, feats[0], pts, nrm, score, off, d, name,
                                             version, check, per_frame, nms)
    n = len(keep)
    return np.column_stack([score[keep], np.full(n, MAX_WIDTH[name]), np.full(n, spec.pad_height),
                            depth, poses[:, :3, :3].reshape(n, 9), poses[:, :3, 3], np.zeros(n)])


#: parallel jaws with a cloud check: grasps tried per point (its best rotation classes, each at
#: the best depth class and at the next), and points looked at per row wanted
ROTATIONS_TRIED = 6
DEPTHS_TRIED = 2
POINTS_PER_ROW = 20


def _first_passing(order: np.ndarray, pts: np.ndarray, score: np.ndarray, nms: float,
                   per_frame: int, place: Any) -> tuple[np.ndarray, list[Any]]:
    """(point indices (n,), their payloads) of the first points of ``order`` (by descending
    score) that ``place`` accepts, greedy ``nms`` apart, at most ``per_frame``.

    ``place(idx)`` -> ((len(idx),) bool accepted, per-point payloads). Points are tried in
    chunks: a chunk's points within ``nms`` of a better one of the chunk or of a kept row are
    not tried (a point beside a better-scored one would be suppressed if that one passes), so
    every point accepted is a row."""
    keep: list[int] = []
    payload: list[Any] = []
    chunk = 64
    for start in range(0, len(order), chunk):
        idx = order[start:start + chunk]
        if keep:   # points inside a kept row's suppression radius are not tried
            far = cKDTree(pts[keep]).query(pts[idx], distance_upper_bound=nms)[0] > nms
            idx = idx[far]
        idx = idx[np.sort(nms_order(pts[idx], score[idx], nms, len(idx)))]
        if not len(idx):
            continue
        placed, items = place(idx)
        for j in np.flatnonzero(placed)[:per_frame - len(keep)]:   # in descending score
            keep.append(int(idx[j]))
            payload.append(items[j])
        if len(keep) == per_frame:
            break
    return np.asarray(keep, np.int64), payload


def _checked_grasps(model: Any, feats: torch.Tensor, pts: np.ndarray, nrm: np.ndarray,
                    score: np.ndarray, off: np.ndarray, d: dict[str, Any], name: str,
                    version: int, check: CloudGraspCheck, per_frame: int, nms: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parallel jaws: (point indices (n,), poses (n, 4, 4), depths (n,)) of the best-scored
    object points whose grasp passes ``check``, greedy ``nms`` apart, at most ``per_frame``
    (:func:`_first_passing`; at most ``POINTS_PER_ROW`` × ``per_frame`` points looked at).

    Per point the candidates are its ``ROTATIONS_TRIED`` most likely rotation classes, each at
    its most likely depth class and the next shallower one (a grasp that hits the object deep may
    fit shallower), in that order; the point takes the first that passes."""
    order = off[np.argsort(-score[off], kind="stable")][:max(1, POINTS_PER_ROW * per_frame)]

    def place(idx: np.ndarray) -> tuple[np.ndarray, list[tuple[np.ndarray, float]]]:
        with torch.no_grad():
            cls = model.classify(feats[idx])
        rot = cls["rotation"].argsort(-1, descending=True).cpu().numpy()[:, :ROTATIONS_TRIED]
        dep = cls["depth"].argmax(-1).cpu().numpy()
        view = cls["view"].argmax(-1).cpu().numpy()
        placed = np.zeros(len(idx), bool)
        poses = np.zeros((len(idx), 4, 4))
        depths = np.zeros(len(idx))
        for r in range(rot.shape[1]):
            for shallower in range(DEPTHS_TRIED):
                pending = np.flatnonzero(~placed)   # only points no earlier try placed
                if not len(pending):
                    break
                P, depth = decode_grasps(pts[idx[pending]], view[pending], rot[pending, r],
                                         np.maximum(dep[pending] - shallower, 0), d["views"],
                                         d["rotations"], d["depths"], FINGER_DEPTH[name],
                                         approach=-nrm[idx[pending]] if version == 2 else None)
                ok = check.check(P, MAX_WIDTH[name], depth)
                hit = pending[ok]
                placed[hit], poses[hit], depths[hit] = True, P[ok], depth[ok]
        return placed, [(poses[j], float(depths[j])) for j in range(len(idx))]

    keep, chosen = _first_passing(order, pts, score, nms, per_frame, place)
    if not len(keep):
        return np.zeros(0, np.int64), np.zeros((0, 4, 4)), np.zeros(0)
    return keep, np.stack([p for p, _ in chosen]), np.asarray([dd for _, dd in chosen])


def _sealed_contacts(pts: np.ndarray, nrm: np.ndarray, score: np.ndarray, off: np.ndarray,
                     check: DepthSealCheck, per_frame: int, nms: float) -> np.ndarray:
    """Suction: indices (n,) of the best-scored object points whose contact (the point, its
    normal) passes ``check``, greedy ``nms`` apart, at most ``per_frame``
    (:func:`_first_passing`; at most ``POINTS_PER_ROW`` × ``per_frame`` points looked at)."""
    order = off[np.argsort(-score[off], kind="stable")][:max(1, POINTS_PER_ROW * per_frame)]
    keep, _ = _first_passing(order, pts, score, nms, per_frame,
                             lambda idx: (check.check(pts[idx], nrm[idx]), [None] * len(idx)))
    return keep


class _DepthFrames:
    """The depth image, intrinsics and camera pose of a split's frames by (scene, frame)."""

    def __init__(self, data: str | Path, split: str) -> None:
        from simmees.datasets import SimMEESFrames

        self.frames = SimMEESFrames(data, split, keys=("depth", "K", "cam_pose"))
        self.index = {self.frames.locate(j): j for j in range(len(self.frames))}

    def __getitem__(self, key: tuple[int, int]) -> dict[str, Any]:
        return self.frames[self.index[key]]


def normal_radius(name: str, config: dict[str, Any]) -> float:
    """The radius (m) whose PCA normal a prediction of ``name`` uses: a cup's lip radius (the
    seal needs that patch flat), else the Darboux radius the dataset's candidates were made
    with (``config``: the manifest's; they approach along −that normal)."""
    if name in CUPS:
        from simmees.assets.end_effectors import get_end_effector

        return float(get_end_effector(name).spec.cup_radius)
    from simmees.config import CandidateConfig

    return float(config.get("candidates", {}).get("darboux_radius",
                                                  CandidateConfig.darboux_radius))


def predict(checkpoints: list[str | Path], data: str | Path, out: str | Path,
            split: str = "test", device: str = "auto", points: int | None = None,
            per_frame: int = 50, nms: float = 0.02, cloud_check: bool = True,
            calibration: dict[str, dict[str, float]] | None = None) -> dict[str, Any]:
    """Write every checkpoint's rows for ``split`` under ``out`` and ``out/selection.json``;
    returns ``{"frames": {ee: n}, "selection": {...}}``. ``points`` per cloud: default the
    checkpoint's training ``points`` (the local-shape features depend on the density).
    ``cloud_check``: parallel-jaw grasps only where they pass :class:`CloudGraspCheck` on the
    frame's cloud (``CHECK_POINTS`` points of the same crop), suction contacts only where they
    pass :class:`DepthSealCheck` on its depth image (the dataset's seal settings); False: each
    point's most likely grasp or contact, unchecked. ``calibration``
    (:func:`simmees.learning.selection.fit_calibration`): the choice compares the end
    effectors' calibrated top scores instead of the raw ones."""
    from simmees.learning.selection import calibrated

    out = Path(out)
    dev = resolve_device(device)
    best: dict[str, tuple[float, str]] = {}
    frames: dict[str, int] = {}
    for path in checkpoints:
        model, ckpt = load_checkpoint(path, str(dev))
        name = ckpt["config"]["end_effector"]
        n_pts = int(points or ckpt["config"].get("points", 2048))
        ds = make_dataset(data, name, split, n_pts, seed=0)
        ds.dense_labels = None  # labels are not read when predicting
        radius = normal_radius(name, ds.config)
        dense = images = None
        if cloud_check and name not in CUPS:
            dense = make_dataset(data, name, split, CHECK_POINTS, seed=0)
            # the check needs positions only: no labels, normals or colours computed or read
            dense.dense_labels, dense.normals, dense.colors = None, False, False
        elif cloud_check and len(ds):   # (an empty split has already been warned about)
            images = _DepthFrames(data, split)
            made_with = config_from_manifest(ds.config)
        for i in range(len(ds)):
            m = ds.meta(i)
            try:
                check: CloudGraspCheck | DepthSealCheck | None = None
                if dense is not None:
                    seen = dense[i]
                    check = CloudGraspCheck(name, seen["points"], seen["cam_pose"])
                sample = ds[i]
                if images is not None:
                    frame = images[(m["scene_id"], m["frame_id"])]
                    check = DepthSealCheck(name, frame["depth"], frame["K"], frame["cam_pose"],
                                           seal=made_with.seal, around=sample["points"],
                                           tolerance=made_with.collision.tolerance)
                rows = _rows(name, model, ckpt, sample, dev, per_frame, nms, seed=i,
                             normal_radius=radius, check=check)
            except ValueError as exc:  # no point left in the crop: an empty frame
                log.warning("%s: %s", name, exc)
                rows = np.zeros((0, row_width(name)))
            write_frame(out, name, m["scene_id"], m["frame_id"], rows)
            key = f"{m['scene_id']}/{m['frame_id']}"
            top = calibrated(float(rows[:, 0].max()), (calibration or {}).get(name)) \
                if len(rows) else -1.0
            if key not in best or top > best[key][0]:
                best[key] = (top, name)
        frames[name] = len(ds)
        log.info("%s: %d frames written to %s", name, len(ds), out / name)
    selection = {k: v[1] for k, v in sorted(best.items())}
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "selection.json", selection, indent=1)
    return {"frames": frames, "selection": selection}
