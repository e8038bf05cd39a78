import numpy as np
import pytest

from simmees.generation.rng import scene_rng


def test_same_inputs_same_stream():
    a = scene_rng(7, 42, "frames").random(5)
    b = scene_rng(7, 42, "frames").random(5)
    np.testing.assert_array_equal(a, b)


def test_streams_differ_by_scene_stage_and_seed():
    base = scene_rng(7, 42, "scene").random(4)
    for other in (scene_rng(7, 43, "scene"), scene_rng(8, 42, "scene"), scene_rng(7, 42, "frames")):
        assert not np.array_equal(base, other.random(4))


def test_bad_stage_and_negative_ids():
    with pytest.raises(ValueError, match="valid stages"):
        scene_rng(0, 0, "render")
    with pytest.raises(ValueError, match=">= 0"):
        scene_rng(-1, 0)
