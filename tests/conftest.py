import numpy as np
import pytest

from kiseki.estimation import compiled
from kiseki.simulation.scenario import load_scenario


@pytest.fixture(scope="module", params=["compiled", "pure"])
def kernel_path(request):
    """Run a module's tests on both paths (STYLE #10: one accelerated path, the same tests
    both ways): numba's kernels, then ``KISEKI_COMPILED=0``. A module opts in with
    ``pytestmark = pytest.mark.usefixtures("kernel_path")``; its module-scoped fixtures that
    run estimators take ``kernel_path`` too, so that they are made once per path."""
    if request.param == "compiled" and not compiled.enabled():
        pytest.skip("numba is not installed (the fast extra): the pure path only")
    mp = pytest.MonkeyPatch()
    if request.param == "pure":
        mp.setenv("KISEKI_COMPILED", "0")
    yield request.param
    mp.undo()


@pytest.fixture(scope="session")
def hayabusa():
    return load_scenario("hayabusa")


@pytest.fixture(scope="session")
def earth(hayabusa):
    return hayabusa.earth()


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(12345)
