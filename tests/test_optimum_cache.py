"""Kept optima (``baselines/optimum_cache.py``): keys that hold every input of a solve, files that fail to load.

The solver is replaced by a stand-in that records its calls and returns a shipped optimum, so
that a test counts solves (a miss) without running IPOPT; one test solves for real, on 20 nodes.
"""
import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest

from baselines import clairvoyant, optimum_cache, solver_defaults
from baselines.optimum_cache import (
    cache_directory,
    kept_optimum,
    nominal_key,
    nominal_optimum,
    solve_key,
    store_solution,
)
from baselines.solution import RendezvousSolution
from towcable_env import model
from towcable_env.gusts import GustSchedule
from towcable_env.scenario import Scenario

TRAINED = Path(__file__).resolve().parents[1] / "agents" / "trained"


@pytest.fixture(scope="module")
def shipped():
    return RendezvousSolution.load(TRAINED / "solution.npz")


@pytest.fixture
def solves(monkeypatch, tmp_path, shipped):
    """A fresh cache (disk and memory) and a stand-in for the solver: the list of its calls."""
    monkeypatch.setenv("TOWCABLE_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(optimum_cache, "_MEMORY", {})
    calls = []

    def best_of_starts(attempts, *, stop_at_first=False, **common):
        calls.append({"attempts": attempts, "stop_at_first": stop_at_first, **common})
        return shipped

    monkeypatch.setattr(optimum_cache, "best_of_starts", best_of_starts)
    return calls


def _forget_memory(monkeypatch):
    monkeypatch.setattr(optimum_cache, "_MEMORY", {})


# -- the key -------------------------------------------------------------------

@pytest.mark.parametrize("arguments", [
    {"initial_state": model.INITIAL_STATE + np.eye(model.STATE_DIM)[0]},
    {"target": model.TARGET_POSITION + (1.0, 0.0)},
    {"params": dataclasses.replace(model.DEFAULT_PARAMS, lower_link_length=450.0)},
    {"safety_margin": 2.0},
    {"touchdown": "soft"},
    {"touchdown": "soft", "max_touchdown_speed": 10.0},
    {"touchdown": "soft", "max_touchdown_speed": math.inf},
])
def test_nominal_key_changes_with_each_argument(arguments):
    assert nominal_key(**arguments) != nominal_key()


@pytest.mark.parametrize("module, name, value", [
    (optimum_cache, "NOMINAL_GUESSES", ((36.0,), (25.0, 45.0))),
    (optimum_cache, "NOMINAL_NODE_COUNTS", (30, 60, 90)),
    (optimum_cache, "CACHE_FORMAT_VERSION", -1),
    (optimum_cache, "code_fingerprint", lambda: "other code"),
    (solver_defaults, "BASE_IPOPT_OPTIONS", {**solver_defaults.BASE_IPOPT_OPTIONS, "tol": 1e-6}),
    (solver_defaults, "WARM_IPOPT_OPTIONS", {**solver_defaults.WARM_IPOPT_OPTIONS, "mu_init": 1e-4}),
    (solver_defaults, "FIRST_STAGE_FALLBACK", {}),
    (solver_defaults, "MIN_SEGMENT_NODES", 10),
])
def test_nominal_key_changes_with_the_solvers_settings(monkeypatch, module, name, value):
    before = nominal_key()
    monkeypatch.setattr(module, name, value)
    assert nominal_key() != before


def test_soft_key_holds_its_guesses(monkeypatch):
    before = nominal_key(touchdown="soft")
    monkeypatch.setattr(optimum_cache, "SOFT_GUESSES", (30.0, 40.0))
    assert nominal_key(touchdown="soft") != before


def test_a_start_away_from_the_default_holds_the_default_optimums_key(monkeypatch):
    """It starts warm from the default start's optimum: whatever changes that one changes it too."""
    start = model.INITIAL_STATE + np.eye(model.STATE_DIM)[0]
    before = nominal_key(start)
    monkeypatch.setattr(optimum_cache, "NOMINAL_GUESSES", optimum_cache.NOMINAL_GUESSES[:1] + ((26.0, 44.0),))
    assert nominal_key(start) != before  # only the default start's own attempts use NOMINAL_GUESSES[1:]


def test_solve_key_fills_in_the_solvers_defaults_and_leaves_out_how_it_runs():
    attempts = [{"node_counts": (20,)}]
    key = solve_key("test", attempts)
    assert solve_key("test", attempts, constraints="operational", speed_margin=0.5) == key  # the defaults
    assert solve_key("test", attempts, constraints="paper") != key
    assert solve_key("test", attempts, ipopt_options={"tol": 1e-6}) != key
    assert solve_key("test", attempts, wind=GustSchedule.paper()) != key
    assert solve_key("test", attempts, stop_at_first=True) != key
    assert solve_key("test", [{"node_counts": (20,), "guess": "a"}]) != solve_key(
        "test", [{"node_counts": (20,), "guess": "b"}])
    assert solve_key("test", attempts, processes=2, progress=True) == key


def test_solve_key_refuses_what_it_cannot_hold(shipped):
    with pytest.raises(ValueError, match="key .* of the kept optimum"):
        solve_key("test", [{"node_counts": (20,), "guess": shipped}])
    with pytest.raises(ValueError, match="not arguments of solve_rendezvous"):
        solve_key("test", [{"node_count": 20}])


# -- kept, read back, re-solved ------------------------------------------------------

def test_a_kept_optimum_is_read_back_without_a_solve(solves, monkeypatch):
    first = nominal_optimum()
    assert len(solves) == 1 and solves[0]["stop_at_first"]
    assert [path.name for path in cache_directory().iterdir()] == [f"{nominal_key()}.npz"]  # no temporary left
    _forget_memory(monkeypatch)
    again = nominal_optimum()
    assert len(solves) == 1
    np.testing.assert_array_equal(again.states, first.states)


def test_a_changed_setting_is_solved_again(solves, monkeypatch):
    nominal_optimum()
    monkeypatch.setitem(solver_defaults.BASE_IPOPT_OPTIONS, "max_iter", 500)
    nominal_optimum()
    assert len(solves) == 2


def _garbage(path, shipped):
    path.write_bytes(b"not an npz")


def _truncated(path, shipped):
    shipped.save(path)
    path.write_bytes(path.read_bytes()[:1000])


def _other_arrays(path, shipped):
    with open(path, "wb") as handle:
        np.savez(handle, weights=np.zeros(3))


def _bad_speed_bound(path, shipped):
    with open(path, "wb") as handle:
        dataclasses.replace(shipped, touchdown="soft", max_touchdown_speed=-1.0).save(handle)


@pytest.mark.parametrize("corrupt", [_garbage, _truncated, _other_arrays, _bad_speed_bound])
def test_a_file_that_fails_to_load_is_a_miss_solved_again_and_rewritten(solves, monkeypatch, shipped, corrupt):
    path = cache_directory() / f"{nominal_key()}.npz"
    path.parent.mkdir(parents=True)
    corrupt(path, shipped)
    with pytest.raises(ValueError):
        RendezvousSolution.load(path)
    with pytest.warns(RuntimeWarning, match=f"{path.name}.* solved again"):
        nominal_optimum()
    assert len(solves) == 1
    np.testing.assert_array_equal(RendezvousSolution.load(path).states, shipped.states)
    assert sorted(os.listdir(path.parent)) == [path.name]


def test_store_writes_beside_the_file_then_replaces_it(solves, monkeypatch, shipped):
    replaced = []
    original = os.replace
    monkeypatch.setattr(os, "replace", lambda source, target: (replaced.append((Path(source), Path(target))),
                                                              original(source, target)))
    store_solution("some-key", shipped)
    ((source, target),) = replaced
    assert target == cache_directory() / "some-key.npz" and source.parent == target.parent and source != target


def test_a_soft_optimum_without_a_speed_limit_keeps_inf(solves, monkeypatch, shipped):
    soft_inf = dataclasses.replace(shipped, touchdown="soft", max_touchdown_speed=math.inf)
    monkeypatch.setattr(optimum_cache, "best_of_starts", lambda attempts, **common: soft_inf)
    nominal_optimum(touchdown="soft", max_touchdown_speed=math.inf)
    _forget_memory(monkeypatch)
    assert nominal_optimum(touchdown="soft", max_touchdown_speed=math.inf).max_touchdown_speed == math.inf


def test_warm_starts_are_resolved_on_a_miss_only(solves, monkeypatch, shipped):
    asked = []
    guesses = {"neighbour": lambda: asked.append(1) or shipped}
    attempts = [{"node_counts": (90,), "guess": "neighbour"}]
    kept_optimum("test", attempts, guesses=guesses)
    assert asked == [1] and solves[0]["attempts"][0]["guess"] is shipped
    kept_optimum("test", attempts, guesses=guesses)
    assert asked == [1] and len(solves) == 1
    with pytest.raises(ValueError, match="'elsewhere'"):
        kept_optimum("test", [{"node_counts": (90,), "guess": "elsewhere"}], guesses=guesses)


def test_kept_optimum_solves_for_real(monkeypatch, tmp_path):
    monkeypatch.setenv("TOWCABLE_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(optimum_cache, "_MEMORY", {})
    attempts = [{"node_counts": (20,), "final_time_guesses": (33.0,)}]
    solution = kept_optimum("test", attempts, progress=False)
    assert solution.stages[-1]["status"] in solver_defaults.SUCCESS_STATUSES
    path = cache_directory() / f"{solve_key('test', attempts)}.npz"
    np.testing.assert_array_equal(RendezvousSolution.load(path).controls, solution.controls)


# -- the clairvoyant's key -------------------------------------------------------------

def _scenario():
    return Scenario(initial_state=model.INITIAL_STATE.copy(), target=model.TARGET_POSITION.copy(),
                    gusts=GustSchedule.paper(), params=model.DEFAULT_PARAMS)


def test_clairvoyant_key_holds_its_continuation_and_the_solvers_options(solves, monkeypatch):
    clairvoyant.clairvoyant_optimum(_scenario())
    assert [call.get("wind") for call in solves] == [None, GustSchedule.paper()]  # the nominal, then J*
    clairvoyant.clairvoyant_optimum(_scenario())
    assert len(solves) == 2
    monkeypatch.setattr(clairvoyant, "CONTINUATION_NODE_COUNTS", (40, 60))
    clairvoyant.clairvoyant_optimum(_scenario())
    assert len(solves) == 3 and solves[-1]["attempts"][1]["node_counts"] == (40, 60, 90)
    monkeypatch.setitem(solver_defaults.WARM_IPOPT_OPTIONS, "mu_init", 1e-4)
    clairvoyant.clairvoyant_optimum(_scenario())
    assert len(solves) == 5  # the nominal it starts from as well


def test_clairvoyant_without_cache_neither_reads_nor_keeps(solves):
    clairvoyant.clairvoyant_optimum(_scenario(), cache=False)
    clairvoyant.clairvoyant_optimum(_scenario(), cache=False)
    assert [call.get("wind") for call in solves] == [None, GustSchedule.paper(), GustSchedule.paper()]
