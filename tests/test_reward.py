"""The reward orders outcomes as the task does: scripted episodes from the optimum."""
import pytest

from baselines.reward_table import MISSES, outcome_table


@pytest.fixture(scope="module")
def outcomes(solution):
    return outcome_table(solution)


def test_scripted_misses_are_the_ones_asked_for(outcomes):
    touchdowns = outcomes[:-1]
    assert [o.termination_reason for o in touchdowns] == ["touchdown"] * len(MISSES)
    for outcome, miss in zip(touchdowns, MISSES):
        assert outcome.miss_distance == pytest.approx(miss, abs=0.05)
    assert outcomes[-1].termination_reason == "time_limit" and outcomes[-1].end_time == pytest.approx(60.0)


@pytest.mark.parametrize("which", ["episode_return", "discounted_return"])
def test_returns_order_0_4_6_50_300_m_then_a_time_out_by_clear_margins(outcomes, which):
    returns = [getattr(o, which) for o in outcomes]
    # 0 m > 4 m > 6 m > 50 m > 300 m > time-out, each step by at least 1 (returns are of order 10-50).
    for better, worse in zip(returns, returns[1:]):
        assert better - worse > 1.0, returns
    assert 10.0 < returns[0] < 100.0


def test_a_time_out_returns_less_than_a_touchdown_far_short(solution):
    """Even a touchdown 1.5 km short of the target beats hovering until the time limit."""
    from baselines.reward_table import scripted_episode

    far = scripted_episode(_policy(solution), "far", solution.target + [1500.0, 0.0])
    assert far.termination_reason == "touchdown" and far.miss_distance > 1400
    assert far.episode_return > outcome_table(solution, misses=())[-1].episode_return


def _policy(solution):
    from baselines.policies import OpenLoopPolicy

    return OpenLoopPolicy(solution)
