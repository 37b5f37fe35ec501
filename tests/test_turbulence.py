"""Dryden turbulence: MIL-HDBK-1797's parameters, the realization's statistics and spectrum, the env's arguments."""
import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.signal import welch

import towcable_env  # noqa: F401  (registers the ids)
from towcable_env.model import AIRCRAFT_LAG
from towcable_env.turbulence import (FOOT, KNOT, KNOT_SPACING, DrydenParameters, dryden_parameters, dryden_psd,
                                     sample_turbulence)


def test_low_altitude_formulas():
    h_ft = 500.0
    p = dryden_parameters(h_ft * FOOT, "moderate")
    factor = 0.177 + 0.000823 * h_ft
    assert p.sigma_w == pytest.approx(0.1 * 30.0 * KNOT, rel=1e-12)
    assert p.sigma_u == pytest.approx(p.sigma_w / factor**0.4, rel=1e-12)
    assert p.length_w == pytest.approx(h_ft * FOOT, rel=1e-12)
    assert p.length_u == pytest.approx(h_ft / factor**1.2 * FOOT, rel=1e-12)


def test_high_altitude_table_and_the_blend_between():
    # 3750 ft and 7500 ft are rows of the table: moderate 10.6 and 10.1 ft/s, L = 1750 ft.
    for altitude_ft, sigma_ft_s in ((3750.0, 10.6), (7500.0, 10.1), (5625.0, 10.35)):
        p = dryden_parameters(altitude_ft * FOOT, "moderate")
        assert p.sigma_u == p.sigma_w == pytest.approx(sigma_ft_s * FOOT, rel=1e-12)
        assert p.length_u == p.length_w == pytest.approx(1750.0 * FOOT, rel=1e-12)
    # Halfway between 1000 ft (low-altitude formulas) and 2000 ft (the table): the mean of the two.
    low, high = dryden_parameters(1000.0 * FOOT, "severe"), dryden_parameters(2000.0 * FOOT, "severe")
    middle = dryden_parameters(1500.0 * FOOT, "severe")
    assert middle.sigma_w == pytest.approx(0.5 * (low.sigma_w + high.sigma_w), rel=1e-12)
    assert middle.length_u == pytest.approx(0.5 * (low.length_u + high.length_u), rel=1e-12)
    assert low.sigma_w == pytest.approx(4.5 * KNOT, rel=1e-12) and low.length_w == pytest.approx(1000 * FOOT)
    assert [dryden_parameters(1500.0, level).sigma_w for level in ("light", "moderate", "severe")] == sorted(
        dryden_parameters(1500.0, level).sigma_w for level in ("light", "moderate", "severe"))


def test_psd_integrates_to_the_variance():
    p = dryden_parameters(1500.0, "moderate")
    for j in range(2):
        total = quad(lambda w: dryden_psd(w, p)[j], 0.0, np.inf, limit=200)[0]
        assert total == pytest.approx([p.sigma_u, p.sigma_w][j] ** 2, rel=1e-6)


def test_long_realizations_match_the_dryden_spectrum_and_sigmas():
    """Eight 4096 s realizations, seed 0, sampled at 10 Hz between the knots (never on one): Welch's estimate
    within 10 % of Dryden's power in each band from 0.005 to 0.6 Hz (the band the module claims), the
    sample standard deviations within 3 % of the sigmas."""
    p = dryden_parameters(1500.0, "moderate")
    rng = np.random.default_rng(0)
    rate, duration = 10.0, 4096.0
    times = np.arange(0.0, duration, 1.0 / rate) + 0.03  # 0.03, 0.13, ...: 0.02 s and more from every knot
    assert np.min(np.abs(times / KNOT_SPACING - np.round(times / KNOT_SPACING))) * KNOT_SPACING > 0.019
    spectra, samples = [], []
    for _ in range(8):
        values = sample_turbulence(rng, p, duration).sample(times)[:, :2]
        samples.append(values)
        frequencies, spectrum = welch(values.T, fs=rate, nperseg=int(1024 * rate), axis=-1)
        spectra.append(spectrum)
    spectrum = np.mean(spectra, axis=0)
    step = frequencies[1] - frequencies[0]
    for low, high in ((0.005, 0.01), (0.01, 0.03), (0.03, 0.1), (0.1, 0.3), (0.3, 0.6)):  # Hz
        band = (frequencies >= low) & (frequencies < high)
        for j in range(2):
            expected = quad(lambda w: dryden_psd(w, p)[j], 2 * np.pi * low, 2 * np.pi * high)[0]
            assert spectrum[j][band].sum() * step == pytest.approx(expected, rel=0.10), (j, low, high)
    sigmas = np.std(np.concatenate(samples), axis=0)
    np.testing.assert_allclose(sigmas, [p.sigma_u, p.sigma_w], rtol=0.03)


def test_interpolant_is_c1_and_its_rate_is_its_derivative():
    realization = sample_turbulence(np.random.default_rng(1), dryden_parameters(1500.0, "severe"), 20.0)
    knots = realization.knots
    for t in (0.0, 0.25, 3.0, 7.6, 12.5):  # knots and between
        before = realization.wind_and_rate(t - 1e-9) if t > 0 else None
        after = realization.wind_and_rate(t + 1e-9)
        if before is not None:
            np.testing.assert_allclose(before, after, atol=1e-6)  # value and rate continuous
        inside, h = t + 0.01, 1e-6
        numeric = (realization.wind(inside + h)
                   - realization.wind(inside - h)) / (2 * h)
        np.testing.assert_allclose(realization.aircraft_acceleration(inside), numeric, atol=1e-6)  # no lag
    np.testing.assert_allclose(realization.wind(2.5), knots[10], atol=1e-15)


@pytest.mark.parametrize("lag", [AIRCRAFT_LAG, (0.3, 4.0)])
def test_the_aircraft_follows_the_turbulence_through_its_lag(lag):
    """The exact lagged response, knot to knot and between, against solve_ivp of ``tau w_a' = w - w_a``."""
    realization = sample_turbulence(np.random.default_rng(2), dryden_parameters(1500.0, "severe"), 30.0,
                                    aircraft_lag=lag)
    tau = np.array(lag)
    knots = np.arange(0.0, 25.0 + 1e-9, KNOT_SPACING)
    lagged, pieces = [realization.knots[0]], []
    for a, b in zip(knots[:-1], knots[1:]):  # piece by piece: the wind's second derivative jumps at knots
        piece = solve_ivp(lambda t, y: (realization.wind(t) - y) / tau, (a, b), lagged[-1], rtol=1e-12, atol=1e-13,
                          dense_output=True)
        lagged.append(piece.y[:, -1])
        pieces.append(piece)
    np.testing.assert_allclose(realization.lagged[: knots.size], lagged, atol=1e-10)
    for t in (0.1, 3.37, 12.5, 24.9):
        expected = (realization.wind(t) - pieces[int(t / KNOT_SPACING)].sol(t)) / tau
        np.testing.assert_allclose(realization.aircraft_acceleration(t), expected, atol=1e-8)


@pytest.mark.parametrize("level", ["light", "moderate", "severe"])
def test_the_aircraft_acceleration_does_not_depend_on_the_knot_spacing(level):
    """Halving the knots' spacing (0.25 to 0.125 s, the same field refined) changes the standard deviation of
    the acceleration the turbulence gives the aircraft by under 5 % (reached: 1.0 % vertically, 0.2 % along
    the path; the instant push of the paper's model grows by 40 %, the reason for the lag). Four 2048 s
    realizations at 1500 m, sampled every 0.01 s."""
    parameters = dryden_parameters(1500.0, level)
    times = np.arange(0.0, 2048.0, 0.01) + 0.003
    spreads = {}
    for spacing in (KNOT_SPACING, KNOT_SPACING / 2):
        accelerations = [sample_turbulence(np.random.default_rng(seed), parameters, 2048.0, spacing,
                                           AIRCRAFT_LAG).sample(times)[:, 2:] for seed in range(4)]
        spreads[spacing] = np.std(np.concatenate(accelerations), axis=0)
    change = spreads[KNOT_SPACING / 2] / spreads[KNOT_SPACING] - 1.0
    assert np.all(np.abs(change) < 0.03), change
    assert spreads[KNOT_SPACING][1] > 0.2 * parameters.sigma_w  # there is an acceleration to compare
    instant = [np.std(sample_turbulence(np.random.default_rng(0), parameters, 2048.0, spacing).sample(times)[:, 3])
               for spacing in (KNOT_SPACING, KNOT_SPACING / 2)]
    assert instant[1] / instant[0] > 1.2  # the wind's own rate: set by the knots, not by the physics


def test_the_refined_realization_passes_through_the_coarser_one():
    parameters = dryden_parameters(1500.0, "moderate")
    coarse = sample_turbulence(np.random.default_rng(8), parameters, 60.0)
    fine = sample_turbulence(np.random.default_rng(8), parameters, 60.0, spacing=KNOT_SPACING / 4)
    np.testing.assert_array_equal(fine.knots[::4][: coarse.knots.shape[0]], coarse.knots)
    assert fine.knots.shape[0] >= 60.0 / fine.spacing
    # The new midpoints have the process's own spread about the coarse interpolant (not zero, not more).
    deviation = fine.knots[2::4, 1][:200] - coarse.sample(np.arange(200) * KNOT_SPACING + 0.125)[:, 1]
    assert 0.01 * parameters.sigma_w < np.std(deviation) < 0.3 * parameters.sigma_w


@pytest.mark.parametrize("level", ["light", "moderate", "severe"])
def test_the_tip_displacement_does_not_depend_on_the_knot_spacing(level):
    """The tip's displacement from its calm path over 30 s (zero action, 16 seeds, the same fields at knots
    0.25 and 0.125 s apart): its RMS changes by under 5 % (reached: 0.25 %)."""
    seeds = list(range(16))
    paths = {}
    for turbulence in (None, {"level": level}, {"level": level, "knot_spacing": KNOT_SPACING / 2}):
        envs = gym.make_vec("CableRendezvous-v0", num_envs=len(seeds), vectorization_mode="vector_entry_point",
                            gusts="none", turbulence=turbulence)
        envs.reset(seed=seeds)
        tips = []
        for _ in range(300):
            _, _, terminated, truncated, info = envs.step(np.zeros((len(seeds), 3)))
            assert not (terminated | truncated).any()
            tips.append(info["tip_position"])
        paths[None if turbulence is None else turbulence.get("knot_spacing", KNOT_SPACING)] = np.array(tips)
    coarse = np.sqrt(np.mean((paths[KNOT_SPACING] - paths[None]) ** 2))
    fine = np.sqrt(np.mean((paths[KNOT_SPACING / 2] - paths[None]) ** 2))
    assert abs(fine / coarse - 1.0) < 0.01, (coarse, fine)
    assert coarse > 1.0  # metres: the turbulence moves the tip


def test_zero_sigmas_are_still_air():
    """A zero intensity is a valid (silent) field: no crash, and the flight of calm air."""
    calm = gym.make("CableRendezvous-v0")
    silent = gym.make("CableRendezvous-v0", turbulence={"level": "moderate", "sigma_u": 0.0, "sigma_w": 0.0})
    calm.reset(seed=4)
    silent.reset(seed=4)
    np.testing.assert_array_equal(silent.unwrapped.scenario.turbulence.knots, 0.0)
    action = np.array([0.2, -0.1, 0.3], dtype=np.float32)
    for _ in range(50):
        first, second = calm.step(action)[4], silent.step(action)[4]
    np.testing.assert_array_equal(first["tip_position"], second["tip_position"])


def test_same_seed_same_turbulence_single_and_vector():
    env = gym.make("CableRendezvous-v0", turbulence="moderate")
    envs = gym.make_vec("CableRendezvous-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        turbulence="moderate")
    env.reset(seed=11)
    envs.reset(seed=10)
    np.testing.assert_array_equal(env.unwrapped.scenario.turbulence.knots, envs.unwrapped.scenarios[1].turbulence.knots)
    again = gym.make("CableRendezvous-v0", turbulence="moderate")
    again.reset(seed=11)
    np.testing.assert_array_equal(again.unwrapped.scenario.turbulence.knots, env.unwrapped.scenario.turbulence.knots)
    other = gym.make("CableRendezvous-v0", turbulence="moderate")
    other.reset(seed=12)
    assert not np.array_equal(other.unwrapped.scenario.turbulence.knots, env.unwrapped.scenario.turbulence.knots)


def test_turbulence_off_leaves_the_scenarios_as_they_were():
    plain, calm = gym.make("CableRendezvous-v0"), gym.make("CableRendezvous-v0", turbulence=None)
    plain.reset(seed=5)
    calm.reset(seed=5)
    assert plain.unwrapped.scenario.gusts == calm.unwrapped.scenario.gusts
    assert calm.unwrapped.scenario.turbulence is None
    # The turbulence is drawn last: the same seed with it draws the same gusts and physics.
    turbulent = gym.make("CableRendezvous-v0", turbulence="severe", randomize_physics=True)
    physical = gym.make("CableRendezvous-v0", randomize_physics=True)
    turbulent.reset(seed=5)
    physical.reset(seed=5)
    assert turbulent.unwrapped.scenario.gusts == physical.unwrapped.scenario.gusts
    assert turbulent.unwrapped.scenario.params == physical.unwrapped.scenario.params
    assert len(turbulent.unwrapped.scenario.gusts.gusts) > 0  # seed 5 has gusts to compare


def test_explicit_sigmas_and_registered_ladder():
    env = gym.make("CableRendezvous-v0", turbulence={"sigma_u": 1.0, "sigma_w": 0.5, "length_w": 300.0})
    env.reset(seed=0)
    p = env.unwrapped.scenario.turbulence.parameters
    assert (p.sigma_u, p.sigma_w, p.length_w) == (1.0, 0.5, 300.0)
    assert p.length_u == pytest.approx(1750 * FOOT)  # moderate's, not given
    sigmas = []
    for env_id in ("CableRendezvousLightTurbulence-v0", "CableRendezvousTurbulent-v0",
                   "CableRendezvousSevereTurbulence-v0"):
        env = gym.make(env_id)
        env.reset(seed=0)
        assert env.unwrapped.config.gusts == "random"
        sigmas.append(env.unwrapped.scenario.turbulence.parameters.sigma_w)
    assert sigmas == sorted(sigmas) and sigmas[1] == pytest.approx(dryden_parameters(1500.0, "moderate").sigma_w)


@pytest.mark.parametrize("turbulence, match", [
    ("hurricane", "turbulence level must be one of"),
    (3, "turbulence must be None, one of"),
    ({"sigma": 1.0}, "unknown keys"),
    ({"sigma_u": -1.0}, "sigma_u"),
    ({"length_w": 0.0}, "length_w"),
    ({"sigma_w": float("nan")}, "sigma_w"),
])
def test_bad_turbulence_arguments_raise(turbulence, match):
    with pytest.raises(ValueError, match=match):
        gym.make("CableRendezvous-v0", turbulence=turbulence)


def test_parameters_validate():
    with pytest.raises(ValueError, match="airspeed"):
        DrydenParameters(1.0, 1.0, 100.0, 100.0, airspeed=0.0)
    with pytest.raises(ValueError, match="altitude"):
        dryden_parameters(-5.0, "light")


def test_clairvoyant_key_holds_the_turbulence_realization():
    """The clairvoyant optimum now knows turbulence (tests/test_clairvoyant.py flies it): two realizations of one
    start are two kept optima, never one reused for the other."""
    from baselines.clairvoyant import clairvoyant_key

    import dataclasses

    env = gym.make("CableRendezvousTurbulent-v0")
    env.reset(seed=1)
    other = env.unwrapped.scenario.turbulence
    env.reset(seed=0)
    scenario = env.unwrapped.scenario
    swapped = dataclasses.replace(scenario, turbulence=other)  # the same gusts and start, another realization
    assert clairvoyant_key(swapped) != clairvoyant_key(scenario)
    assert clairvoyant_key(dataclasses.replace(scenario)) == clairvoyant_key(scenario)
