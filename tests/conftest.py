import numpy as np
import pytest

from kiseki.io.scenario import load_scenario


@pytest.fixture(scope="session")
def hayabusa():
    return load_scenario("hayabusa")


@pytest.fixture(scope="session")
def earth(hayabusa):
    return hayabusa.earth()


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(12345)
