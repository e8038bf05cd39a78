"""The scene file's schema and its checks, one home for both writer and reader: the format
version, the image datasets, the expected dtypes and shapes of every dataset, and
:func:`scene_problems`, which ``verify`` runs on every file and ``write_scene`` runs before it
marks a file complete (docs/format.md)."""

from __future__ import annotations

import json

import h5py
import numpy as np

from simmees import stages

__all__ = ["FORMAT_VERSION", "IMAGE_KEYS", "SCENE_SCHEMA", "EE_SCHEMA", "scene_problems"]

FORMAT_VERSION = "1.0"


#: per-frame image datasets: chunked one frame per chunk, lzf-compressed
IMAGE_KEYS = ("rgb", "depth", "instance_mask", "semantic_mask", "normals", "depth_sensor")


#: dataset -> (dtype, shape with symbols K instances, F frames, H, W, N cloud points)
SCENE_SCHEMA: dict[str, tuple[str, tuple]] = {
    "scene/instance_id": ("int32", ("K",)), "scene/object_id": ("int32", ("K",)),
    "scene/name": ("S", ("K",)), "scene/category": ("S", ("K",)),
    "scene/category_id": ("uint16", ("K",)), "scene/level": ("int8", ("K",)),
    "scene/scale": ("float64", ("K",)), "scene/mass": ("float64", ("K",)),
    "scene/friction": ("float64", ("K",)), "scene/pose": ("float64", ("K", 4, 4)),
    "frames/rgb": ("uint8", ("F", "H", "W", 3)), "frames/depth": ("float32", ("F", "H", "W")),
    "frames/instance_mask": ("uint16", ("F", "H", "W")),
    "frames/semantic_mask": ("uint16", ("F", "H", "W")),
    "frames/K": ("float64", ("F", 3, 3)), "frames/cam_pose": ("float64", ("F", 4, 4)),
    "frames/viewpoint": ("float64", ("F", 3)), "frames/light_position": ("float64", ("F", 3)),
    "frames/light_radius": ("float64", ("F",)), "frames/light_intensity": ("float64", ("F",)),
    "frames/light_temperature": ("float64", ("F",)), "frames/light_rgb": ("float64", ("F", 3)),
    "frames/light_color": ("S", ("F",)), "frames/boxes_2d": ("int32", ("F", "K", 4)),
    "frames/visible_pixels": ("int32", ("F", "K")), "frames/box3d_center": ("float64", ("K", 3)),
    "frames/box3d_extents": ("float64", ("K", 3)),
    "frames/box3d_rotation": ("float64", ("K", 3, 3)),
    "frames/instance_ids": ("int32", ("K",)), "frames/semantic_ids": ("uint16", ("K",)),
    "cloud/points": ("float32", ("N", 3)), "cloud/normals": ("float32", ("N", 3)),
    "cloud/instance_ids": ("int32", ("N",)),
}


#: per end effector, relative to end_effectors/<name>/ (M candidates)
EE_SCHEMA: dict[str, tuple[str, tuple]] = {
    "candidates/poses": ("float64", ("M", 4, 4)), "candidates/widths": ("float64", ("M",)),
    "candidates/depths": ("float64", ("M",)), "candidates/instance_ids": ("int32", ("M",)),
    "candidates/points": ("float64", ("M", 3)), "candidates/normals": ("float64", ("M", 3)),
    "label": ("int8", ("M",)), "stages/dynamics": ("int8", ("M",)),
    "dynamics/reason": ("S", ("M",)), "dynamics/lift": ("float64", ("M",)),
}


def _check(ds: h5py.Dataset, path: str, dtype: str, shape: tuple, dims: dict, out: list,
           read: bool = True) -> None:
    """Dtype, shape (symbols bound in ``dims``) and, when ``read``, finite values of ``ds``."""
    if dtype == "S":
        if ds.dtype.kind != "S":
            out.append(f"{path}: dtype {ds.dtype}, expected bytes")
    elif ds.dtype != np.dtype(dtype):
        out.append(f"{path}: dtype {ds.dtype}, expected {dtype}")
    if len(ds.shape) != len(shape):
        out.append(f"{path}: shape {ds.shape}, expected {shape}")
        return
    for got, want in zip(ds.shape, shape, strict=True):
        if isinstance(want, str):
            want = dims.setdefault(want, got)
        if got != want:
            out.append(f"{path}: shape {ds.shape}, expected {shape} with {dims}")
            return
    if not read:
        return
    try:
        arr = ds[()]  # read in full: a truncated or corrupted (checksum) chunk raises here
    except OSError as exc:
        out.append(f"{path}: unreadable, corrupted or truncated ({exc})")
        return
    if ds.dtype.kind == "f" and path.split("/")[-1] != "lift" and not np.isfinite(arr).all():
        out.append(f"{path}: {int((~np.isfinite(arr)).sum())} NaN/inf values")


def _unit_problems(arr: np.ndarray, path: str, out: list) -> None:
    n = np.linalg.norm(np.asarray(arr, np.float64).reshape(-1, 3), axis=1)
    if len(n) and np.abs(n - 1).max() > 1e-3:
        out.append(f"{path}: {int((np.abs(n - 1) > 1e-3).sum())} vector(s) not of unit length "
                   f"(norms {n.min():.3g}..{n.max():.3g})")


def _rotation_problems(poses: np.ndarray, path: str, out: list) -> None:
    R = np.asarray(poses, np.float64).reshape(-1, 4, 4)[:, :3, :3]
    if not len(R):
        return
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    bad = (err > 1e-4) | (np.linalg.det(R) < 0)
    if bad.any():
        out.append(f"{path}: {int(bad.sum())} pose(s) without a proper rotation")


def _unread_problems(f: h5py.File, name: str) -> list[str]:
    """Read every dataset outside :data:`SCENE_SCHEMA` (candidates, stages, extras, ...)."""
    out: list[str] = []

    def visit(key: str, obj) -> None:
        if isinstance(obj, h5py.Dataset) and key not in SCENE_SCHEMA:
            try:
                obj[()]
            except OSError as exc:
                out.append(f"{name}: {key}: unreadable, corrupted or truncated ({exc})")

    f.visititems(visit)
    return out


def _value_problems(f: h5py.File, name: str, out: list) -> None:
    """Physical values of the instances and the cloud (run after the schema passed)."""
    for key, low, strict in (("scale", 0.0, True), ("mass", 0.0, True),
                             ("friction", 0.0, False)):
        v = f[f"scene/{key}"][()]
        bad = (v <= low) if strict else (v < low)
        if bad.any():
            out.append(f"{name}: scene/{key}: {int(bad.sum())} value(s) "
                       f"{'<=' if strict else '<'} {low:g} (min {v.min():.3g})")
    _rotation_problems(f["scene/pose"][()], f"{name}: scene/pose", out)
    _unit_problems(f["cloud/normals"][()], f"{name}: cloud/normals", out)
    k = len(f["scene/instance_id"])
    ids = f["cloud/instance_ids"][()]
    if len(ids) and (ids.min() < 1 or ids.max() > k):
        out.append(f"{name}: cloud/instance_ids: outside 1..{k}")


def _check_effector(
    g: h5py.Group, name: str, ablations: bool, k: int, out: list, capped: bool = False
) -> tuple[int, int]:
    kind = str(g.attrs.get("kind", ""))
    if kind not in stages.KINDS:
        out.append(f"{name}: unknown kind {kind!r}")
        return 0, 0
    dims: dict = {}
    schema = dict(EE_SCHEMA)
    for s in stages.analytic_stages(kind) + (stages.analytic_ablation(kind)[:1] if ablations
                                             else ()):
        schema[f"stages/{s}"] = ("int8", ("M",))
    if ablations:
        schema.update({f"stages/{stages.DYNAMICS_SINGLE}": ("int8", ("M",)),
                       "dynamics_single/reason": ("S", ("M",)),
                       "dynamics_single/lift": ("float64", ("M",))})
    for key, (dtype, shape) in schema.items():
        if key not in g:
            out.append(f"{name}/{key}: missing")
        else:
            _check(g[key], f"{name}/{key}", dtype, shape, dims, out)
    if out:
        return 0, 0
    for s, ds in g["stages"].items():
        v = ds[()]
        if not np.isin(v, (-1, 0, 1)).all():
            out.append(f"{name}/stages/{s}: values outside {{-1, 0, 1}}")
    st = {k: v[()] for k, v in g["stages"].items()}
    passed = stages.passed(st, stages.analytic_stages(kind))
    # a capped scene (meta ``max_trials``: benchmarks sample the trials) leaves the other
    # passes without a verdict on purpose: unknown, which the Datasets serve as ignore
    if not capped and np.any(passed & (st["dynamics"] == -1)):
        out.append(f"{name}: {int((passed & (st['dynamics'] == -1)).sum())} analytic passes "
                   "without a dynamics verdict")
    label = g["label"][()]
    if not np.array_equal(label, stages.label(kind, st)):
        out.append(f"{name}/label: disagrees with the stages (method stages and dynamics)")
    lift = g["dynamics/lift"][()]
    if not np.array_equal(np.isnan(lift), st["dynamics"] == -1):
        out.append(f"{name}/dynamics/lift: NaN must mark exactly the trials not run")
    ids = g["candidates/instance_ids"][()]
    if len(ids) and (ids.min() < 1 or ids.max() > k):
        out.append(f"{name}/candidates/instance_ids: outside 1..{k}")
    _rotation_problems(g["candidates/poses"][()], f"{name}/candidates/poses", out)
    _unit_problems(g["candidates/normals"][()], f"{name}/candidates/normals", out)
    return len(label), int((label == 1).sum())


def scene_problems(
    f: h5py.File, name: str, manifest: dict | None = None, images: bool = True
) -> tuple[list[str], dict[str, tuple[int, int]], int]:
    """The checks of :func:`verify_scene_file` on an open scene file ``f`` (named ``name`` in
    the messages); ``images=False`` checks the images' dtypes and shapes without reading them
    (what :func:`~simmees.datasets.format.write_scene` runs before it marks a file complete)."""
    problems: list[str] = []
    counts: dict[str, tuple[int, int]] = {}
    if str(f.attrs.get("format_version", "")).split(".")[0] != FORMAT_VERSION.split(".")[0]:
        problems.append(f"{name}: format version {f.attrs.get('format_version')!r}")
    bad_attrs = []
    for attr in ("meta", "end_effectors"):
        try:
            json.loads(f.attrs[attr])
        except KeyError:
            bad_attrs.append(f"{name}: attribute {attr!r} missing")
        except (TypeError, ValueError, OSError) as exc:  # OSError: a corrupted attribute heap
            bad_attrs.append(f"{name}: attribute {attr!r} is not valid JSON ({exc})")
    if bad_attrs:  # the checks below read them
        return problems + bad_attrs, counts, 0
    dims: dict = {}
    try:
        for key, (dtype, shape) in SCENE_SCHEMA.items():
            if key not in f:
                problems.append(f"{name}: {key} missing")
            else:
                read = images or key.removeprefix("frames/") not in IMAGE_KEYS
                _check(f[key], f"{name}: {key}", dtype, shape, dims, problems, read)
        k = dims.get("K", 0)
        if "scene/instance_id" in f and not np.array_equal(
                f["scene/instance_id"][()], np.arange(1, k + 1)):
            problems.append(f"{name}: instance ids are not 1..K")
        if not problems:
            _value_problems(f, name, problems)
        if images:  # every other dataset too: a checksum fails only when its chunk is read
            problems += _unread_problems(f, name)
        if manifest is not None:
            for attr in ("config_hash", "library_fingerprint"):
                if str(f.attrs.get(attr)) != str(manifest.get(attr)):
                    problems.append(f"{name}: {attr} {f.attrs.get(attr)} differs "
                                    f"from the manifest's {manifest.get(attr)}")
        ees = list(manifest["end_effectors"]) if manifest else \
            json.loads(f.attrs.get("end_effectors", "[]"))
        ablations = bool(manifest.get("ablations")) if manifest else False
        capped = json.loads(f.attrs["meta"]).get("max_trials") is not None
        for ee in ees:
            if f"end_effectors/{ee}" not in f:
                problems.append(f"{name}: end effector {ee} missing")
                continue
            sub: list[str] = []
            counts[ee] = _check_effector(f["end_effectors"][ee], ee, ablations, k, sub, capped)
            problems += [f"{name}: {p}" for p in sub]
    except (OSError, KeyError, ValueError, IndexError) as exc:  # truncated chunks, broken
        # groups and heaps, checksums
        problems.append(f"{name}: unreadable ({type(exc).__name__}: {exc})")
    return problems, counts, int(dims.get("F", 0))
