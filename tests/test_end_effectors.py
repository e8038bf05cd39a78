"""End-effector models: specs, frames, convex parts, spec files."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import trimesh

from simmees.assets.end_effectors import (
    END_EFFECTORS,
    EndEffector,
    EndEffectorSpec,
    get_end_effector,
)


def _bounds(parts):
    v = np.concatenate([m.vertices for m in parts])
    return v.min(axis=0), v.max(axis=0)


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="fetch, robotiq_2f140, suction_15mm, suction_25mm"):
        get_end_effector("panda")


@pytest.mark.parametrize("name", END_EFFECTORS)
def test_parts_are_closed_convex_and_keyed(name):
    ee = get_end_effector(name)
    parts = ee.convex_parts()
    expected = ("body",) if ee.is_suction else ("palm", "left_finger", "right_finger")
    assert tuple(parts) == expected == ee.link_names
    for pieces in parts.values():
        for m in pieces:
            assert m.is_watertight and m.is_convex and m.volume > 0
    whole = ee.mesh()
    lo, hi = _bounds([m for ps in parts.values() for m in ps])
    np.testing.assert_allclose(whole.bounds, [lo, hi], atol=1e-9)


def test_spec_values_match_the_paper():
    assert get_end_effector("suction_15mm").spec.force_limit == 20.0
    assert get_end_effector("suction_25mm").spec.force_limit == 30.0
    for name in ("suction_15mm", "suction_25mm"):
        assert get_end_effector(name).spec.bend_limit == pytest.approx(math.radians(7))
    assert get_end_effector("suction_15mm").spec.cup_radius == 0.015
    assert get_end_effector("suction_25mm").spec.cup_radius == 0.025
    r = get_end_effector("robotiq_2f140").spec
    assert r.max_width == pytest.approx(0.14) and r.closing_force_range == (10.0, 125.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.max_width = 0.2  # type: ignore[misc]


def test_fetch_detail_contains_the_authors_box_model():
    ee = get_end_effector("fetch")
    palm = ee.convex_parts()["palm"][0]
    np.testing.assert_allclose(palm.extents, [0.12, 0.13, 0.074], atol=1e-9)
    parts = ee.convex_parts()
    left, right = parts["left_finger"][0], parts["right_finger"][0]
    np.testing.assert_allclose(left.extents, [0.0605, 0.014, 0.025], atol=1e-9)
    assert left.bounds[0, 1] - right.bounds[1, 1] == pytest.approx(0.0783)


@pytest.mark.parametrize("name", ["fetch", "robotiq_2f140"])
def test_primitive_is_graspnet_style_and_inside_the_detail(name):
    ee = get_end_effector(name)
    s = ee.spec
    prim, detail = ee.convex_parts(primitive=True), ee.convex_parts()
    for link in ("left_finger", "right_finger"):   # same fingers: same sampling
        np.testing.assert_allclose(prim[link][0].bounds, detail[link][0].bounds)
    lo, hi = _bounds(prim["palm"])
    assert hi[2] - lo[2] == pytest.approx(s.finger_height)      # finger-tall, not palm-tall
    assert hi[0] == pytest.approx(-s.finger_depth)
    assert lo[0] == pytest.approx(-s.finger_depth - s.finger_thickness - 0.05)
    pts = np.concatenate([trimesh.sample.volume_mesh(m, 400) for m in prim["palm"]])
    inside = np.any([part.contains(pts) for part in detail["palm"]], axis=0)
    assert inside.all()      # the primitive can only miss collisions


@pytest.mark.parametrize("name", ["fetch", "robotiq_2f140"])
@pytest.mark.parametrize("width,depth", [(None, 0.0), (0.03, 0.02), (0.0, 0.05)])
def test_parallel_jaw_frame(name, width, depth):
    ee = get_end_effector(name)
    w = ee.spec.max_width if width is None else width
    parts = ee.convex_parts(width, depth)
    llo, lhi = _bounds(parts["left_finger"])
    rlo, rhi = _bounds(parts["right_finger"])
    assert lhi[0] == pytest.approx(depth) and rhi[0] == pytest.approx(depth)  # fingertips
    assert llo[1] == pytest.approx(w / 2) and rhi[1] == pytest.approx(-w / 2)  # pad faces
    plo, phi = _bounds(parts["palm"])
    assert phi[0] <= depth - ee.spec.finger_depth + 1e-9  # palm behind the finger length
    box = ee.closing_region(width, depth)
    np.testing.assert_allclose(box[:, 1], [-w / 2, w / 2])
    assert box[1, 0] == pytest.approx(depth)
    assert ee.base_pose(depth)[0, 3] < plo[0] + 0.05


def test_width_outside_stroke_raises():
    with pytest.raises(ValueError, match="outside"):
        get_end_effector("fetch").mesh(width=0.2)


def test_suction_frame_lip_at_origin():
    for name in ("suction_15mm", "suction_25mm"):
        ee = get_end_effector(name)
        lo, hi = ee.mesh().bounds
        assert hi[0] == pytest.approx(0.0)
        assert hi[1] == pytest.approx(ee.spec.cup_radius, rel=1e-6)
        assert lo[0] == pytest.approx(-ee.spec.cup_height - ee.spec.shaft_length)


def test_robotiq_linkage_is_bulkier_than_its_boxes():
    ee = get_end_effector("robotiq_2f140")
    detail = ee.mesh().bounds
    prim = ee.primitive_mesh().bounds
    assert detail[1, 1] > prim[1, 1] + 0.01  # knuckles stick out past the finger boxes


def test_spec_file_with_meshes_toml(tmp_path):
    palm = trimesh.creation.box((0.05, 0.08, 0.04))
    palm.apply_translation([-0.065, 0, 0])
    finger = trimesh.util.concatenate([
        trimesh.creation.box(bounds=[[-0.04, 0.0, -0.01], [0.0, 0.01, 0.01]]),
        trimesh.creation.box(bounds=[[-0.05, 0.0, -0.012], [-0.035, 0.02, 0.012]]),
    ])
    palm.export(tmp_path / "palm.stl")
    finger.export(tmp_path / "finger.stl")
    (tmp_path / "mine.toml").write_text(
        'name = "mine"\nkind = "parallel_jaw"\nmass = 0.5\nmax_width = 0.06\n'
        "finger_depth = 0.04\nfinger_thickness = 0.01\nfinger_height = 0.02\npad_length = 0.03\n"
        "pad_height = 0.02\npalm_depth = 0.05\npalm_width = 0.08\npalm_height = 0.04\n"
        'closing_force = 20.0\n[meshes]\npalm = "palm.stl"\nfinger = "finger.stl"\n'
    )
    ee = EndEffector.from_spec_file(tmp_path / "mine.toml")
    parts = ee.convex_parts(width=0.04)
    assert len(parts["left_finger"]) == 2 and len(parts["palm"]) == 1
    assert _bounds(parts["left_finger"])[0][1] == pytest.approx(0.02)
    assert _bounds(parts["right_finger"])[1][1] == pytest.approx(-0.02)
    assert len(ee.mesh(width=0.04).faces) == len(palm.faces) + 2 * len(finger.faces)


def test_spec_file_json_and_yaml_round_trip(tmp_path):
    spec = get_end_effector("suction_25mm").spec
    d = spec.to_dict()
    (tmp_path / "cup.json").write_text(json.dumps(d))
    assert EndEffector.from_spec_file(tmp_path / "cup.json").spec == spec
    import yaml

    d2 = dict(d, name="cup2", bend_limit_deg=5.0)
    del d2["bend_limit"]
    (tmp_path / "cup.yaml").write_text(yaml.safe_dump(d2))
    ee = EndEffector.from_spec_file(tmp_path / "cup.yaml")
    assert ee.spec.bend_limit == pytest.approx(math.radians(5.0))
    assert ee.convex_parts()["body"]


def test_spec_validation():
    with pytest.raises(ValueError, match="kind"):
        EndEffectorSpec(name="x", kind="magnet", mass=1.0)
    with pytest.raises(ValueError, match="cup_radius"):
        EndEffectorSpec(name="x", kind="suction", mass=1.0)
    with pytest.raises(ValueError, match="unknown end-effector setting"):
        EndEffectorSpec.from_dict({"name": "x", "kind": "suction", "colour": "red"})
