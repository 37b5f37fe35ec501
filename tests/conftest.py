"""Fixtures shared by the baseline tests: one coarse optimum and its tracker per session."""
import importlib.util

import pytest

# RLlib's test runs where Ray is installed (its own environment in .ci/run: Ray pins its
# own Gymnasium); elsewhere it is not collected, rather than skipped.
collect_ignore = [] if importlib.util.find_spec("ray") else ["test_rllib.py"]

from baselines.lqr import LQRTracker
from baselines.pseudospectral import solve_rendezvous


@pytest.fixture(scope="session")
def solution():
    """The operational optimum on a coarse mesh (N = 30 -> 50, about 1 s)."""
    return solve_rendezvous(node_counts=(30, 50), final_time_guesses=(35.0,), progress=False)


@pytest.fixture(scope="session")
def tracker(solution):
    return LQRTracker(solution)


@pytest.fixture(scope="session", autouse=True)
def optimum_cache(tmp_path_factory):
    """Optima solved by the tests are kept in a fresh directory, not in the user's cache."""
    import os

    previous = os.environ.get("TOWCABLE_CACHE_DIR")
    os.environ["TOWCABLE_CACHE_DIR"] = str(tmp_path_factory.mktemp("towcable-cache"))
    yield
    if previous is None:
        os.environ.pop("TOWCABLE_CACHE_DIR", None)
    else:
        os.environ["TOWCABLE_CACHE_DIR"] = previous
