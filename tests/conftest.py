"""Taichi is initialised once for the whole session (f64, offline cache on);
every test shares it."""

import pytest

from taichirod.runtime import init_taichi


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    return init_taichi("cpu")


# Property tests are deterministic (a fixed derivation of examples, no example
# database), like everything else in the suite.
try:
    from hypothesis import settings

    settings.register_profile("taichirod", derandomize=True, database=None)
    settings.load_profile("taichirod")
except ImportError:  # pragma: no cover
    pass
