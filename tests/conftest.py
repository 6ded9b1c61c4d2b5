"""Taichi is initialised once for the whole session (f64, offline cache on);
every test shares it."""

import pytest

from taichirod.runtime import init_taichi


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    return init_taichi("cpu")
