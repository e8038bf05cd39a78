"""``simmees export``: a dataset folder's labels in other systems' formats (docs/format.md).

Pure h5py + numpy + json (no simulator, no pickle). Three formats:

``graspnet`` / ``suctionnet``
    One ``.npy`` per (end effector, scene, frame), the layout of :mod:`simmees.eval.submission`
    (so ``simmees check-submission`` and ``evaluate`` read an export as a submission)::

        OUT/<end_effector>/scene_000042/frame_0003.npy

    Rows are the candidates whose target instance is visible in that frame
    (``frames/visible_pixels[f, k - 1] > 0``), in candidate order, expressed in the frame's
    CAMERA frame (OpenCV optical), metres, float64. Parallel jaws (``graspnet``): graspnetAPI
    ``GraspGroup`` rows (N, 17) ``score, width, height, depth, R (9, row-major), t (3),
    object_id`` with ``R = R_cam_grasp`` (x approach, y closing), ``t`` the grasp centre,
    ``height = 0.02``. Suction (``suctionnet``): suctionnetAPI rows (N, 8) ``score,
    direction (3), point (3), object_id`` with direction = the OUTWARD surface normal. ``score``
    = the label (1 positive, 0 negative); ``positives_only`` drops the negatives. ``object_id``
    = the instance id 1..K (the value in ``instance_mask``; ``scene/object_id[k - 1]`` is the
    library id).

``paper``
    The Sim-MEES authors' per-scene label files, as pickle-free JSON, world frame, CENTIMETRES::

        OUT/stage_42/stage_42_candidates_after_seal.json            suction (approach, seal)
        OUT/stage_42/stage_42_seal_simulation_candidates.json       suction (dynamics)
        OUT/stage_42/stage_42_grasp_candidates_after_overlap.json   parallel jaw (analytic)
        OUT/stage_42/stage_42_grasp_simulation_candidates.json      parallel jaw (dynamics)

    Each a dict keyed by instance number (``"1"``..``"K"``, JSON keys are strings) of dicts with
    the authors' key names (see :data:`PAPER_KEYS`), including the original misspelling
    ``translation__after_exp_fail``. Rotations (3, 3) world, translations (3,) cm. Suction
    rotations have column 0 = the OUTWARD normal: ``R_paper = R_ours @ diag(-1, -1, 1)`` (our
    x = −normal flipped; y flipped too so the matrix stays a proper rotation). Parallel-jaw
    rotations are ours (x approach, y closing), translations the grasp centre.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from simmees import stages
from simmees._io import write_json_atomic
from simmees.datasets.format import EffectorRecord, SceneRecord, read_scene, scene_filename
from simmees.datasets.manifest import read_manifest, read_split
from simmees.pinhole import rigid_inverse

log = logging.getLogger(__name__)

__all__ = [
    "FORMATS",
    "GRASP_HEIGHT",
    "PAPER_KEYS",
    "SUCTION_FLIP",
    "ExportError",
    "ExportSummary",
    "frame_rows",
    "grasp_rows",
    "suction_rows",
    "grasp_rows_to_world",
    "suction_rows_to_world",
    "paper_labels",
    "paper_file_stems",
    "export_dataset",
]

FORMATS = ("graspnet", "suctionnet", "paper")
#: graspnetAPI's fixed gripper height column, m
GRASP_HEIGHT = 0.02
#: our suction rotation -> the paper's (column 0 = outward normal, still a proper rotation)
SUCTION_FLIP = np.diag([-1.0, -1.0, 1.0])
M_TO_CM = 100.0
#: file stem suffix per end effector, after the authors' names (others: ``_<name>``)
_PAPER_SUFFIX = {"suction_15mm": "", "suction_25mm": "_2.5cm", "fetch": "", "robotiq_2f140": "_roq"}
#: per file kind, the keys of each instance's dict (in the authors' order)
PAPER_KEYS: dict[str, tuple[str, ...]] = {
    "candidates_after_seal": (
        "segmentation_id", "object_name", "rotation_after_seal_pass",
        "translation_after_seal_pass", "rotation_after_seal_fail", "translation_after_seal_fail",
        "translation_after_collision_pass", "rotation_after_collision_pass",
        "translation_after_collision_fail", "rotation_after_collision_fail", "total_candidates",
        "total_candidates_pass_collision", "total_candidates_pass_seal"),
    "grasp_candidates_after_overlap": (
        "segmentation_id", "object_name", "rotation_after_overlap_pass",
        "translation_after_overlap_pass", "rotation_after_overlap_fail",
        "translation_after_overlap_fail", "translation_after_collision_pass",
        "rotation_after_collision_pass", "translation_after_collision_fail",
        "rotation_after_collision_fail", "total_candidates", "total_candidates_pass_collision",
        "total_candidates_pass_overlap"),
    "simulation_candidates": (
        "rotation_after_exp_success", "translation_after_exp_success", "rotation_after_exp_fail",
        "translation__after_exp_fail", "object_mass"),
}


class ExportError(ValueError):
    """A request that cannot be exported (message names the problem and the fix)."""


@dataclass
class ExportSummary:
    """What :func:`export_dataset` wrote: ``files`` and ``rows`` per end effector."""

    out: Path
    format: str
    scenes: int = 0
    files: dict[str, int] = field(default_factory=dict)
    rows: dict[str, int] = field(default_factory=dict)


def _select(record: SceneRecord, ee: EffectorRecord, frame: int, positives_only: bool
            ) -> np.ndarray:
    """Candidate indices (n,) whose target is visible in ``frame`` (and positive if asked)."""
    visible = np.asarray(record.frames["visible_pixels"][frame]) > 0  # (K,), column k = id k+1
    ids = np.asarray(ee.candidates["instance_ids"], np.int64)
    ok = (ids >= 1) & (ids <= len(visible))
    keep = np.zeros(len(ids), bool)
    keep[ok] = visible[ids[ok] - 1]
    if positives_only:
        keep &= np.asarray(ee.label) == 1
    return np.flatnonzero(keep)


def grasp_rows(ee: EffectorRecord, cam_pose: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """graspnetAPI rows (n, 17) float64 of candidates ``idx`` in the camera ``cam_pose``
    (T_world_camera, (4, 4), m): score, width, height, depth, R_cam_grasp (row-major),
    t_cam (m), object_id (instance id)."""
    T = rigid_inverse(cam_pose) @ np.asarray(ee.candidates["poses"])[idx]
    n = len(idx)
    rows = np.empty((n, 17))
    rows[:, 0] = np.asarray(ee.label, np.float64)[idx]
    rows[:, 1] = np.asarray(ee.candidates["widths"], np.float64)[idx]
    rows[:, 2] = GRASP_HEIGHT
    rows[:, 3] = np.asarray(ee.candidates["depths"], np.float64)[idx]
    rows[:, 4:13] = T[:, :3, :3].reshape(n, 9)
    rows[:, 13:16] = T[:, :3, 3]
    rows[:, 16] = np.asarray(ee.candidates["instance_ids"], np.float64)[idx]
    return rows


def suction_rows(ee: EffectorRecord, cam_pose: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """suctionnetAPI rows (n, 8) float64 in the camera ``cam_pose`` (T_world_camera): score,
    direction = outward unit normal (camera frame), point (camera frame, m), object_id."""
    T = rigid_inverse(cam_pose) @ np.asarray(ee.candidates["poses"])[idx]
    n = len(idx)
    rows = np.empty((n, 8))
    rows[:, 0] = np.asarray(ee.label, np.float64)[idx]
    rows[:, 1:4] = -T[:, :3, 0]  # our x axis is the inward approach
    rows[:, 4:7] = T[:, :3, 3]
    rows[:, 7] = np.asarray(ee.candidates["instance_ids"], np.float64)[idx]
    return rows


def frame_rows(record: SceneRecord, name: str, frame: int, positives_only: bool = False
               ) -> tuple[np.ndarray, np.ndarray]:
    """(rows, candidate indices) of end effector ``name`` in ``frame``: (n, 17) graspnetAPI rows
    for a parallel jaw, (n, 8) suctionnetAPI rows for a suction cup; camera frame, m."""
    ee = record.end_effectors[name]
    idx = _select(record, ee, frame, positives_only)
    cam = record.frames["cam_pose"][frame]
    rows = suction_rows(ee, cam, idx) if ee.kind == "suction" else grasp_rows(ee, cam, idx)
    return rows, idx


def grasp_rows_to_world(rows: np.ndarray, cam_pose: np.ndarray) -> dict[str, np.ndarray]:
    """Undo :func:`grasp_rows`: ``poses`` (n, 4, 4) T_world_grasp, ``widths``, ``depths``,
    ``scores``, ``instance_ids`` (n,)."""
    rows = np.asarray(rows, np.float64).reshape(-1, 17)
    n = len(rows)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = rows[:, 4:13].reshape(n, 3, 3)
    T[:, :3, 3] = rows[:, 13:16]
    return {"poses": np.asarray(cam_pose, np.float64) @ T, "widths": rows[:, 1],
            "depths": rows[:, 3], "scores": rows[:, 0], "instance_ids": rows[:, 16].astype(int)}


def suction_rows_to_world(rows: np.ndarray, cam_pose: np.ndarray) -> dict[str, np.ndarray]:
    """Undo :func:`suction_rows`: world ``points`` (n, 3) m, outward ``normals`` (n, 3),
    ``scores``, ``instance_ids`` (n,)."""
    rows = np.asarray(rows, np.float64).reshape(-1, 8)
    cam = np.asarray(cam_pose, np.float64)
    return {"points": rows[:, 4:7] @ cam[:3, :3].T + cam[:3, 3],
            "normals": rows[:, 1:4] @ cam[:3, :3].T, "scores": rows[:, 0],
            "instance_ids": rows[:, 7].astype(int)}


# --- the paper's label files -------------------------------------------------------------------
def paper_file_stems(name: str, kind: str) -> tuple[str, str]:
    """(analytic, simulation) file-name stems without ``stage_<id>_`` for end effector ``name``
    of ``kind`` (``suction`` / ``parallel_jaw``), after the authors' names."""
    sfx = _PAPER_SUFFIX.get(name, f"_{name}")
    if kind == "suction":
        return f"candidates_after_seal{sfx}", f"seal_simulation_candidates{sfx}"
    return f"grasp_candidates_after_overlap{sfx}", f"grasp_simulation_candidates{sfx}"


def _rt(poses: np.ndarray, mask: np.ndarray, suction: bool) -> tuple[list, list]:
    """(rotations as nested lists (n, 3, 3), translations in cm (n, 3)) of ``poses[mask]``."""
    sel = poses[mask]
    rot = sel[:, :3, :3] @ SUCTION_FLIP if suction else sel[:, :3, :3]
    return rot.tolist(), (sel[:, :3, 3] * M_TO_CM).tolist()


def paper_labels(record: SceneRecord, name: str) -> tuple[dict, dict]:
    """The authors' two label dicts for one end effector of one scene: (analytic, simulation),
    keyed by instance number (str). Units cm (translations), kg (``object_mass``).

    Mapping (stages of docs/format.md): suction ``collision`` = ``approach``; ``seal`` lists hold
    the approach passes split by ``seal``. Parallel jaw ``collision`` = ``collision``;
    ``overlap`` lists hold the collision passes split by ``closing_region``. Simulation:
    ``exp_success`` = the candidates with ``label`` 1, ``exp_fail`` = method-analytic passes whose
    ``dynamics`` trial failed.
    """
    ee = record.end_effectors[name]
    suction = ee.kind == "suction"
    st = {k: np.asarray(v) for k, v in ee.stages.items()}
    first, second = stages.analytic_stages(ee.kind)
    word = "seal" if suction else "overlap"
    poses = np.asarray(ee.candidates["poses"], np.float64)
    ids = np.asarray(ee.candidates["instance_ids"])
    label = np.asarray(ee.label)
    analytic: dict[str, dict] = {}
    simulation: dict[str, dict] = {}
    inst = record.instances
    for k, iid in enumerate(np.asarray(inst["instance_id"]).tolist()):
        mine = ids == iid
        coll = mine & (st[first] == 1)
        second_pass = coll & (st[second] == 1)
        a: dict = {"segmentation_id": int(iid), "object_name": str(inst["name"][k])}
        a[f"rotation_after_{word}_pass"], a[f"translation_after_{word}_pass"] = _rt(
            poses, second_pass, suction)
        a[f"rotation_after_{word}_fail"], a[f"translation_after_{word}_fail"] = _rt(
            poses, coll & ~second_pass, suction)
        a["rotation_after_collision_pass"], a["translation_after_collision_pass"] = _rt(
            poses, coll, suction)
        a["rotation_after_collision_fail"], a["translation_after_collision_fail"] = _rt(
            poses, mine & ~coll, suction)
        a["total_candidates"] = int(mine.sum())
        a["total_candidates_pass_collision"] = int(coll.sum())
        a[f"total_candidates_pass_{word}"] = int(second_pass.sum())
        keys = PAPER_KEYS["candidates_after_seal" if suction else "grasp_candidates_after_overlap"]
        analytic[str(iid)] = {key: a[key] for key in keys}
        s: dict = {}
        ok = mine & (label == 1)
        bad = second_pass & (st["dynamics"] == 0)
        s["rotation_after_exp_success"], s["translation_after_exp_success"] = _rt(
            poses, ok, suction)
        s["rotation_after_exp_fail"], s["translation__after_exp_fail"] = _rt(poses, bad, suction)
        s["object_mass"] = float(inst["mass"][k])
        simulation[str(iid)] = s
    return analytic, simulation


def _write_json(path: Path, data: dict) -> None:
    write_json_atomic(path, data)  # float repr: float64 round-trips exactly


def _scene_ids(data: Path, split: str | None) -> list[int]:
    man = read_manifest(data)
    done = {int(s) for s, e in man["scenes"].items() if e.get("status") == "complete"}
    if split is None or split == "all":
        return sorted(done)
    return [s for s in read_split(data, split) if s in done]


def export_dataset(
    data: str | Path, out: str | Path, fmt: str, split: str | None = None,
    end_effectors: list[str] | None = None, positives_only: bool = False,
) -> ExportSummary:
    """Export the complete scenes of ``data`` (all, or those of ``split``) to ``out`` in format
    ``fmt`` (see the module docstring). ``graspnet`` writes the parallel-jaw end effectors,
    ``suctionnet`` the suction ones, ``paper`` both. Raises :class:`ExportError` for an unknown
    format / split / end effector or a folder without a manifest."""
    data, out = Path(data), Path(out)
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; valid formats: {', '.join(FORMATS)}")
    try:
        man = read_manifest(data)
        sids = _scene_ids(data, split)
    except FileNotFoundError:
        raise ExportError(f"{data} has no manifest.json; is it a dataset folder?") from None
    except ValueError as exc:
        raise ExportError(str(exc)) from None
    known = list(man.get("end_effectors", []))
    names = end_effectors or known
    bad = [n for n in names if n not in known]
    if bad:
        raise ExportError(f"end effector(s) {', '.join(bad)} not in {data}; it has "
                          f"{', '.join(known)}")
    summary = ExportSummary(out=out, format=fmt)
    out.mkdir(parents=True, exist_ok=True)
    for sid in sids:
        rec = read_scene(data / "scenes" / scene_filename(sid), frames=False)
        summary.scenes += 1
        for name in names:
            ee = rec.end_effectors[name]
            if fmt == "paper":
                folder = out / f"stage_{sid}"
                folder.mkdir(parents=True, exist_ok=True)
                for stem, labels in zip(paper_file_stems(name, ee.kind),
                                        paper_labels(rec, name), strict=True):
                    _write_json(folder / f"stage_{sid}_{stem}.json", labels)
                summary.files[name] = summary.files.get(name, 0) + 2
                summary.rows[name] = summary.rows.get(name, 0) + len(ee)
                continue
            if (ee.kind == "suction") != (fmt == "suctionnet"):
                continue
            for f in range(rec.num_frames):
                rows, _ = frame_rows(rec, name, f, positives_only)
                path = out / name / f"scene_{sid:06d}" / f"frame_{f:04d}.npy"
                path.parent.mkdir(parents=True, exist_ok=True)
                np.save(path, rows)
                summary.files[name] = summary.files.get(name, 0) + 1
                summary.rows[name] = summary.rows.get(name, 0) + len(rows)
    if fmt != "paper" and not summary.files and summary.scenes:
        kind = "suction" if fmt == "suctionnet" else "parallel-jaw"
        raise ExportError(f"{data} has no {kind} end effector to export as {fmt} "
                          f"(it has {', '.join(names)})")
    (out / "export.json").write_text(json.dumps({
        "format": fmt, "source": str(data), "config_hash": man.get("config_hash"),
        "scenes": sids, "positives_only": positives_only, "end_effectors": summary.files,
        "units": "cm" if fmt == "paper" else "m",
        "frame": "world" if fmt == "paper" else "camera (OpenCV optical)",
    }, indent=1))
    log.info("exported %d scenes of %s as %s to %s", summary.scenes, data, fmt, out)
    return summary
