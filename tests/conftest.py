import pytest
from tiny_config import tiny_toml


@pytest.fixture(scope="session")
def builtin_library():
    from simmees.assets import ObjectLibrary

    return ObjectLibrary.builtin()


#: a tiny demo-preset config (160 x 120 frames, few candidates) for end-to-end tests
TINY_CONFIG = tiny_toml()


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """One generated 3-scene dataset (all four end effectors) shared by the read-side tests."""
    from simmees.cli import main

    base = tmp_path_factory.mktemp("tiny_dataset")
    cfg = base / "tiny.toml"
    cfg.write_text(TINY_CONFIG)
    out = base / "data"
    assert main(["-q", "generate", "--config", str(cfg), "--out", str(out), "--scenes", "3",
                 "--workers", "2"]) == 0
    return out
