import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simmees.config import (
    Config,
    ConfigError,
    config_from_dict,
    config_hash,
    config_to_dict,
    get_preset,
    load_config,
    save_config,
    validate_config,
)


def test_paper_preset_has_the_papers_values():
    cfg = get_preset("paper")
    assert (cfg.scene.min_objects, cfg.scene.max_objects) == (1, 20)
    assert cfg.scene.scale_range == (1.0, 1.5)
    assert cfg.scene.friction_range == (0.0, 1.0)
    assert cfg.scene.drop_xy_range == (-0.1, 0.1) and cfg.scene.drop_z_range == (0.5, 0.8)
    assert cfg.scene.drop_interval == 0.5
    assert cfg.frames.frames_per_scene == 800
    assert cfg.frames.viewpoint.rho_range == (0.5, 10.0)
    assert cfg.frames.viewpoint.phi_range == (0.0, math.pi / 2)
    assert (cfg.seal.rings, cfg.seal.vertices_per_ring, cfg.seal.max_spring_strain) == (15, 64, 0.1)
    assert cfg.num_scenes == 500


def test_demo_preset_is_small_and_distinct():
    demo = get_preset("demo")
    assert demo.num_scenes < 10 and demo.frames.frames_per_scene < 10
    assert config_hash(demo) != config_hash(get_preset("paper"))


@pytest.mark.parametrize("suffix", [".toml", ".yaml", ".json"])
@pytest.mark.parametrize("preset", ["paper", "demo"])
def test_round_trip_through_files(tmp_path, suffix, preset):
    cfg = get_preset(preset)
    cfg.seed = 17
    path = tmp_path / f"cfg{suffix}"
    save_config(cfg, path)
    back = load_config(path)
    assert back == cfg
    assert config_hash(back) == config_hash(cfg)


def test_partial_file_overrides_only_what_it_names(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text('preset = "demo"\nseed = 3\n[scene]\nmax_objects = 12\n')
    cfg = load_config(path)
    demo = get_preset("demo")
    assert cfg.seed == 3 and cfg.scene.max_objects == 12
    assert cfg.scene.min_objects == demo.scene.min_objects
    assert cfg.frames == demo.frames and cfg.scene.scale_range == demo.scene.scale_range


def test_unknown_setting_names_the_valid_ones(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[scene]\nmax_object = 5\n")
    with pytest.raises(ConfigError, match=r"unknown setting\(s\) max_object.*max_objects"):
        load_config(path)


def test_wrong_type_is_reported_with_its_location():
    with pytest.raises(ConfigError, match="scene.scale_range: expected 2 values"):
        config_from_dict({"scene": {"scale_range": [1.0]}})
    with pytest.raises(ConfigError, match="seed: expected int"):
        config_from_dict({"seed": "zero"})


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[scene\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="unknown config format"):
        load_config(tmp_path / "x.ini")


def test_unknown_preset_lists_valid_ones():
    with pytest.raises(ConfigError, match="valid presets: demo, paper"):
        get_preset("huge")


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    max_objects=st.integers(1, 40),
    strain=st.floats(0.01, 0.5),
    rho=st.tuples(st.floats(0.1, 2.0), st.floats(2.0, 20.0)),
)
def test_dict_round_trip_property(seed, max_objects, strain, rho):
    cfg = Config(seed=seed)
    cfg.scene.max_objects = max_objects
    cfg.seal.max_spring_strain = strain
    cfg.frames.viewpoint.rho_range = rho
    back = config_from_dict(config_to_dict(cfg))
    assert back == cfg
    assert dataclasses.asdict(back) == dataclasses.asdict(cfg)


# --- validation: every setting checked up front, errors name the dotted setting ---------------
def _fields(obj, prefix=""):
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            yield from _fields(v, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}"


def _set(cfg, dotted, value):
    *path, last = dotted.split(".")
    obj = cfg
    for p in path:
        obj = getattr(obj, p)
    setattr(obj, last, value)


def test_every_setting_has_a_rule_and_the_presets_pass():
    from simmees.config import RULES, validate_config

    assert set(_fields(Config())) == set(RULES)
    for name in ("paper", "demo"):
        validate_config(get_preset(name))


#: settings and values that no run can use (the issue's cases first)
BAD = [
    ("scene.scale_range", (-1.0, 1.2)), ("scene.scale_range", (1.5, 1.0)),
    ("scene.time_step", -0.01), ("dynamics.time_step", 0.0), ("dynamics.min_lift", math.nan),
    ("dynamics.mode", "sideways"), ("candidates.grasp_points_per_object", -3),
    ("candidates.suction_points_per_object", -1), ("frames.renderer", "vulkan"),
    ("frames.camera.fov_x_deg", 190.0), ("scene.friction_range", (0.2, math.inf)),
    ("seal.rings", 0), ("dynamics.shake", 1), ("num_scenes", 0), ("frames.light.colors", {}),
    ("frames.light.colors", {"led": -5.0}), ("frames.camera.width", 2.5),
]


@pytest.mark.parametrize(("name", "value"), BAD)
def test_bad_values_are_refused_naming_the_setting(name, value):
    from simmees.config import validate_config

    cfg = get_preset("demo")
    _set(cfg, name, value)
    with pytest.raises(ConfigError, match=rf"^bad config: {name}: "):
        validate_config(cfg)


def test_cross_field_rules():
    from simmees.config import validate_config

    cfg = get_preset("demo")
    cfg.scene.min_objects, cfg.scene.max_objects = 5, 2
    with pytest.raises(ConfigError, match="scene.min_objects: 5 > scene.max_objects 2"):
        validate_config(cfg)
    cfg = get_preset("demo")
    cfg.frames.camera.near = 30.0
    with pytest.raises(ConfigError, match="frames.camera.near"):
        validate_config(cfg)


_NUMERIC = sorted(n for n in _fields(Config())
                  if isinstance(eval("c." + n, {"c": Config()}), float))
_RANGES = sorted(n for n in _fields(Config())
                 if isinstance(eval("c." + n, {"c": Config()}), tuple))


@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(_NUMERIC),
       value=st.one_of(st.just(math.nan), st.just(math.inf), st.just(-math.inf),
                       st.floats(max_value=-1e-9, allow_nan=False), st.text(max_size=3)))
def test_numbers_never_nan_inf_or_wrong_signed_slip_through(name, value):
    """A NaN/inf or non-number anywhere is refused; a negative one wherever the rule says >= 0
    or > 0; the message names the setting."""
    from simmees.config import RULES, validate_config

    cfg = Config()
    _set(cfg, name, value)
    must_fail = not isinstance(value, float) or not math.isfinite(value) or RULES[name] in (
        ">0", ">=0") or RULES[name].startswith("(")
    if must_fail:
        with pytest.raises(ConfigError, match=rf"{name}: "):
            validate_config(cfg)
    else:
        validate_config(cfg)


@settings(max_examples=100, deadline=None)
@given(name=st.sampled_from(_RANGES),
       lo=st.floats(-10, 10, allow_nan=False), hi=st.floats(-10, 10, allow_nan=False))
def test_ranges_need_low_le_high_within_bounds(name, lo, hi):
    from simmees.config import RULES, validate_config

    cfg = Config()
    _set(cfg, name, (lo, hi))
    rule = RULES[name]
    ok = lo <= hi and (rule == "range" or (lo > 0 if rule == "range>0" else lo >= 0))
    if ok:
        validate_config(cfg)
    else:
        with pytest.raises(ConfigError, match=rf"{name}: "):
            validate_config(cfg)


def test_load_config_refuses_a_bad_value_naming_file_and_setting(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('preset = "demo"\n[dynamics]\nmode = "sideways"\n')
    with pytest.raises(ConfigError, match=r"bad.toml: bad config: dynamics.mode: unknown value"):
        load_config(p)


def test_generate_with_a_bad_setting_exits_2_before_any_work(tmp_path, capsys):
    from simmees.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text('preset = "demo"\n[scene]\nscale_range = [-1.0, 1.2]\n')
    out = tmp_path / "out"
    assert main(["generate", "--config", str(bad), "--out", str(out)]) == 2
    assert "scene.scale_range: low must be > 0, got -1.0" in capsys.readouterr().err
    assert main(["generate", "--seed", "-3", "--out", str(out)]) == 2
    assert "seed: must be >= 0, got -3" in capsys.readouterr().err
    assert not out.exists()


def test_a_manifest_without_a_later_dynamics_setting_reads_as_it_was_made():
    """A dynamics setting added after a dataset was written (``jaw_light_iterations``) is
    missing from its manifest: :func:`config_from_manifest` gives it the value that reproduces
    the trials it was made with (off), so the judge re-simulates it as made and its hash is the
    one stored; a user file missing it gets today's default (on), which hashes differently."""
    from simmees.config import config_from_manifest, config_to_dict

    data = config_to_dict(Config())
    for name in ("jaw_light_iterations", "jaw_light_mass"):
        del data["dynamics"][name]
    made = config_from_manifest(data)
    assert made.dynamics.jaw_light_iterations == 0
    off = Config()
    off.dynamics.jaw_light_iterations = 0
    old_hash = config_hash(off)
    assert config_hash(made) == old_hash
    user = config_from_dict(data)
    assert user.dynamics.jaw_light_iterations == 300
    assert config_hash(user) != old_hash
    # a manifest written now keeps its setting
    assert config_from_manifest(config_to_dict(Config())).dynamics.jaw_light_iterations == 300


def test_a_manifest_without_the_rotation_symmetry_reads_as_the_full_turn_sampler():
    """Datasets made before ``candidates.grasp_rotation_symmetry`` spread the jaw rotations over
    the full turn: their manifest reads as ``1`` and keeps its hash; today's default (2) hashes
    differently (its candidates differ)."""
    from simmees.config import config_from_manifest, config_to_dict

    data = config_to_dict(Config())
    del data["candidates"]["grasp_rotation_symmetry"]
    made = config_from_manifest(data)
    assert made.candidates.grasp_rotation_symmetry == 1
    full = Config()
    full.candidates.grasp_rotation_symmetry = 1
    assert config_hash(made) == config_hash(full) != config_hash(Config())
    assert config_from_dict(data).candidates.grasp_rotation_symmetry == 2
    bad = Config()
    bad.candidates.grasp_rotation_symmetry = 0
    with pytest.raises(ConfigError, match="grasp_rotation_symmetry"):
        validate_config(bad)
