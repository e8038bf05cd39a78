import os

import pytest


@pytest.fixture(scope="session")
def builtin_library():
    from simmees.assets import ObjectLibrary

    return ObjectLibrary.builtin()


def pytest_configure(config):
    # Keep test runs off the user's real cache only when asked; CI uses the default cache.
    os.environ.setdefault("SIMMEES_LOG_LEVEL", "WARNING")
