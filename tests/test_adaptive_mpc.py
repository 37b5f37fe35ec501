"""The parametric NLP, the plan tracker, the oracle and the adaptive NMPC (issue 17)."""
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agents.episodes import run_episodes
from agents.robustness import cell_kwargs
from baselines.adaptive_mpc import AdaptiveNMPCPolicy, Belief, OracleNMPCPolicy, PlanTracker
from baselines.optimum_cache import nominal_optimum
from baselines.rendezvous_problem import RendezvousProblem
from towcable_env import model
from towcable_env.model import true_scales


@pytest.fixture(scope="module")
def nominal():
    return nominal_optimum(model.INITIAL_STATE, model.TARGET_POSITION)


def scaled_params(mass, drag):
    """CableParams whose payload mass and both drag factors are scaled, as the env's randomization does."""
    base = model.DEFAULT_PARAMS
    return dataclasses.replace(base, payload_density=base.payload_density * mass,
                               cable_drag_coefficient=base.cable_drag_coefficient * drag,
                               payload_drag_coefficient=base.payload_drag_coefficient * drag)


def test_parametric_nlp_at_unit_scales_is_the_plain_one(nominal):
    plain = RendezvousProblem(30).solve(model.INITIAL_STATE, guess=nominal)
    parametric = RendezvousProblem(30, parametric=True, aircraft_lag=model.AIRCRAFT_LAG).solve(
        model.INITIAL_STATE, guess=nominal)
    assert parametric.cost == pytest.approx(plain.cost, rel=1e-9)
    assert np.max(np.abs(parametric.states - plain.states) / model.STATE_SCALE) < 1e-7


@pytest.mark.parametrize("terminal", ["hard", "penalty"])
def test_parametric_plan_reintegrates_in_the_true_model(nominal, terminal):
    """A plan made with scales and a held wind flies, in the model with those parameters and that wind (the
    aircraft's lagged wind relaxing from 0), where its nodes say: the NLP's parameters enter where they should."""
    mass, drag, wind, lag = 1.15, 0.85, np.array([3.0, -2.0]), np.array(model.AIRCRAFT_LAG)
    problem = RendezvousProblem(60, parametric=True, terminal=terminal, aircraft_lag=tuple(lag))
    plan = problem.solve(model.INITIAL_STATE, guess=nominal, payload_mass_scale=mass, drag_scale=drag, wind=wind)
    params = scaled_params(mass, drag)
    assert true_scales(params) == pytest.approx((mass, drag), rel=1e-12)

    def rhs(t, state):
        push = wind / lag * np.exp(-t / lag)
        return model.state_derivative(state, plan.control_at(t), wind, push, params=params)

    flown = solve_ivp(rhs, (0.0, plan.final_time), model.INITIAL_STATE, rtol=1e-9, atol=1e-9 * model.STATE_SCALE)
    error = np.abs(flown.y[:, -1] - plan.states[-1]) / model.STATE_SCALE
    assert np.max(error) < 1e-6, error  # reached: 1.5e-8 (N = 60)
    tip = model.tip_position(flown.y[:, -1])
    # Hard: on the target (2e-6 m reached); the penalty's planned miss is 0.019 m.
    assert np.hypot(*(tip - model.TARGET_POSITION)) < (1e-4 if terminal == "hard" else 0.05)
    # The same plan flown in the nominal model misses: the parameters matter.
    nominal_rhs = lambda t, s: model.state_derivative(s, plan.control_at(t))  # noqa: E731
    calm = solve_ivp(nominal_rhs, (0.0, plan.final_time), model.INITIAL_STATE, rtol=1e-9,
                     atol=1e-9 * model.STATE_SCALE)
    assert np.hypot(*(model.tip_position(calm.y[:, -1]) - model.TARGET_POSITION)) > 100.0  # 190 m


def test_penalty_ending_needs_a_parametric_problem():
    with pytest.raises(ValueError, match="parametric"):
        RendezvousProblem(30, terminal="penalty")
    with pytest.raises(ValueError, match="parametric problem"):
        RendezvousProblem(30).solve(model.INITIAL_STATE, drag_scale=1.1)


def test_tracker_pulls_a_perturbed_flight_back_to_the_plan(nominal):
    """The discrete LQR about the nominal optimum: from a start 20 m and 2 m/s off, the tracked flight ends
    nearer the plan's end than the open-loop one (the model's own RK4 steps)."""
    dt = 0.1
    tracker = PlanTracker(nominal, 0.0, dt, Belief(), (0.0, 0.0))
    start = model.INITIAL_STATE + np.array([0, 20.0, 0, 0, 0, 2.0, 0, 0, 0, 0])

    def fly(feedback):
        state = start.copy()
        for k in range(int(nominal.final_time / dt)):
            t = k * dt
            control = tracker.control(state, t) if feedback else tracker.controls[k]
            control = np.clip(control, -model.CONTROL_BOUNDS, model.CONTROL_BOUNDS)
            state = solve_ivp(lambda _, s: model.state_derivative(s, control), (t, t + dt), state, rtol=1e-9,
                              atol=1e-9 * model.STATE_SCALE).y[:, -1]
        return np.hypot(*(model.tip_position(state) - model.tip_position(nominal.state_at(t + dt))))

    tracked, open_loop = fly(True), fly(False)
    assert tracked < 0.2 * open_loop, (tracked, open_loop)


def test_oracle_knows_the_physics():
    """Told the true parameters, NMPC flies every physics-randomized calm episode to the target (nominal
    NMPC: 45 % of the study's), every re-solve converged. Seeds 3014 and 3027 are two of the eight of 200
    where an oracle that re-solved at once from the hanging start failed its re-solves and left its bounds."""
    policy = OracleNMPCPolicy()
    result = run_episodes(policy, [3000, 3001, 3014, 3027], env_kwargs=cell_kwargs("none", "on"), label="oracle")
    assert result.success.all(), (result.miss, result.reasons)
    assert np.nanmax(result.miss) < 0.5
    assert policy.solve_statistics()["failures"] == 0, policy.failed


def test_bad_arguments():
    with pytest.raises(ValueError, match="terminal"):
        AdaptiveNMPCPolicy(terminal="soft")
    with pytest.raises(ValueError, match="feedback"):
        AdaptiveNMPCPolicy(feedback="pid")
    with pytest.raises(ValueError, match="back_off"):
        AdaptiveNMPCPolicy(back_off=-1.0)
    with pytest.raises(ValueError, match="privileged"):
        OracleNMPCPolicy().predict(np.zeros(17, dtype=np.float32))
    uneven = dataclasses.replace(model.DEFAULT_PARAMS, cable_drag_coefficient=2.0)
    with pytest.raises(ValueError, match="more than a payload-mass scale"):
        true_scales(uneven)


def test_study_rows_build_with_settings_for_keys():
    """The robustness study's optional rows (agents.robustness.OPTIONAL_ROWS) build these policies, each keyed by
    its settings: the back-off row against the 1 m margin differs only in back_off."""
    from agents.robustness import OPTIONAL_ROWS

    names = ("oracle", "oracle-penalty", "adaptive-hard", "adaptive-penalty", "adaptive-1m")
    built = {name: OPTIONAL_ROWS[name]()[1] for name in names}
    assert [policy.privileged for policy in built.values()] == [True, True, False, False, False]
    assert built["adaptive-penalty"].terminal == "penalty" and built["adaptive-hard"].terminal == "hard"
    assert repr(built["oracle-penalty"]) == repr(built["oracle"]).replace("terminal='hard'", "terminal='penalty'")
    assert repr(built["oracle-penalty"]) != repr(built["oracle"])
    assert built["adaptive-1m"].back_off == 0.0 < built["adaptive-hard"].back_off
    assert repr(built["adaptive-1m"]).replace("back_off=0", "back_off=3") == repr(built["adaptive-hard"])
    assert all("0x" not in repr(policy) for policy in built.values())
