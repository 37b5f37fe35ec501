"""The paper's experiment: the optimum, flown through the two gusts open loop and tracked.

:func:`fly` runs any policy with an SB3 model's ``predict`` through
``CableRendezvous-v0`` and records its trajectory; :func:`plot_paper_figures`
draws the paper's Figures 3 to 9 (nominal, open loop with gusts, closed loop
with gusts). The CLI's ``towcable solve`` and ``towcable track`` call these.

The results, as the site's tables read them: :func:`solve_comparison` and
:func:`track_comparison` give our column of the table beside the paper's figures
(:data:`PAPER`), :func:`write_comparison` keeps it in ``paper_comparison.csv`` (one column
per problem, each written by its own run); :func:`random_gust_trackers` flies the trackers
on seeded random-gust episodes (``tracker_random_gusts.csv``, :func:`write_trackers`).
"""
from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

import towcable_env  # noqa: F401  (registers the environment)
from towcable_env import model
from towcable_env.files import save_figure_atomically, write_rows_atomically

#: The paper's aircraft: pushed by the gusts instantly (docs/model.md), as its experiment is reproduced.
PAPER_AIRCRAFT_LAG = (0.0, 0.0)
#: The paper's published figures: Sgarioto and Trivailo, "Cable assisted rendezvous for aircraft with surface
#: locations", IFAC 2005 (docs/model.md): the optimum's t_f (s) and cost J, its re-integration check (the largest
#: difference, % of a state's range), the tip's miss (m) through its two gusts open loop and with LQR, and the
#: solve's wall time (s; N = 30 -> 90, DIRECT + SNOPT on a Pentium 4). The one copy of them in the project.
PAPER = {
    "final_time": 32.78,
    "cost": 3.0390037,
    "verification_error_percent": 1.04,
    "open_loop_miss": 8.63,
    "lqr_miss": 1.82,
    "solve_seconds": 4314.89,
}


@dataclasses.dataclass
class Flight:
    """One episode: times (k+1,), SI states (k+1, 10), SI controls (k, 3), tips (k+1, 2), the last info and the
    aircraft's lag (s, x and y) it flew with (None: the nominal)."""

    label: str
    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    tips: np.ndarray
    info: dict
    aircraft_lag: tuple | None = None

    @property
    def miss_distance(self) -> float:
        return float(self.info.get("miss_distance", np.nan))


def fly(policy, label: str, gusts="paper", env_kwargs: dict | None = None, seed: int = 0, options: dict | None = None,
        env_id: str = "CableRendezvous-v0") -> Flight:
    """Fly ``policy`` for one episode of ``env_id`` (``CableRendezvous-v0``; ``CableDelivery-v0``) from the paper's start.

    ``gusts``: the reset option (``"paper"``, ``"none"``, a schedule), or None for the env's own
    (``env_kwargs``' ``gusts``; calm air unless given). ``predict`` is called as SB3 calls a recurrent
    policy, on a batch of one with ``state`` and ``episode_start``, so that the baselines that plan
    per episode (:class:`baselines.episodic.EpisodicPolicy`) start a controller for it.
    """
    env = gym.make(env_id, **{"gusts": "none", **(env_kwargs or {})})
    observation, info = env.reset(seed=seed, options={**({} if gusts is None else {"gusts": gusts}), **(options or {})})
    unwrapped = env.unwrapped
    times, states, controls, tips = [0.0], [unwrapped.state], [], [info["tip_position"]]
    policy_state, episode_start = None, np.ones(1, dtype=bool)
    while True:
        action, policy_state = policy.predict(observation[None], state=policy_state, episode_start=episode_start,
                                              deterministic=True)
        episode_start[:] = False
        action = np.asarray(action).reshape(3)
        observation, _, terminated, truncated, info = env.step(action)
        controls.append(np.clip(action, -1, 1) * model.CONTROL_BOUNDS)
        times.append(info["time"])
        states.append(unwrapped.state)
        tips.append(info["tip_position"])
        if terminated or truncated:
            break
    lag = tuple(float(value) for value in unwrapped.scenario.gusts.aircraft_lag)
    env.close()
    return Flight(label, np.array(times), np.array(states), np.array(controls), np.array(tips), info, lag)


def nominal_flight(solution, samples: int = 400) -> Flight:
    """The optimum's continuous trajectory, sampled (label ``nominal``)."""
    times = np.linspace(0.0, solution.final_time, samples)
    states = np.array([solution.state_at(t) for t in times])
    controls = np.array([solution.control_at(t) for t in times])
    return Flight("nominal", times, states, controls, model.tip_position(states, solution.params),
                  {"miss_distance": 0.0})


_FIGURES = (
    # (file, title, [(panel title, y label, function of flight -> (t, values))])
    ("fig3_horizontal.png", "Aircraft horizontal motion", [
        ("horizontal displacement", "x (m)", lambda f: (f.times, f.states[:, 0])),
        ("horizontal velocity", "xd (m/s)", lambda f: (f.times, f.states[:, 5]))]),
    ("fig4_vertical.png", "Aircraft vertical motion", [
        ("vertical displacement", "y (m)", lambda f: (f.times, f.states[:, 1])),
        ("vertical velocity", "yd (m/s)", lambda f: (f.times, f.states[:, 6]))]),
    ("fig5_upper_link.png", "Upper link", [
        ("angle", "theta1 (deg)", lambda f: (f.times, np.degrees(f.states[:, 2]))),
        ("rate", "theta1d (deg/s)", lambda f: (f.times, np.degrees(f.states[:, 7])))]),
    ("fig6_lower_link.png", "Lower link", [
        ("angle", "theta2 (deg)", lambda f: (f.times, np.degrees(f.states[:, 3]))),
        ("rate", "theta2d (deg/s)", lambda f: (f.times, np.degrees(f.states[:, 8])))]),
    ("fig7_reel.png", "Upper-link length", [
        ("length", "l (m)", lambda f: (f.times, f.states[:, 4])),
        ("rate", "ld (m/s)", lambda f: (f.times, f.states[:, 9]))]),
    ("fig8_controls.png", "Controls", [
        ("u1 = xdd (air-relative)", "m/s^2", lambda f: _control_steps(f, 0)),
        ("u2 = ydd (air-relative)", "m/s^2", lambda f: _control_steps(f, 1)),
        ("u3 = ldd", "m/s^2", lambda f: _control_steps(f, 2))]),
)


def _control_steps(flight: Flight, index: int):
    if len(flight.controls) == len(flight.times):  # sampled (nominal)
        return flight.times, flight.controls[:, index]
    return flight.times[:-1], flight.controls[:, index]


def decorate_side_view(axis, target, title: str) -> None:
    """Target, ground, labels and legend of an x-y plot of the flight."""
    axis.plot(*target, marker="x", color="purple", ms=12, mew=3, ls="none", label="target")
    axis.axhline(model.GROUND_HEIGHT, color="saddlebrown", lw=1)
    axis.set_xlabel("x (m)")
    axis.set_ylabel("y (m)")
    axis.set_title(title)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)


def plot_paper_figures(flights: list[Flight], directory, target=model.TARGET_POSITION) -> list[Path]:
    """The paper's Figures 3 to 9 as PNG files in ``directory``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    styles = {"nominal": dict(color="black", lw=2.0), "open loop": dict(color="tab:red", ls="--"),
              "LQR": dict(color="tab:blue", ls="-.")}
    paths = []
    for name, title, panels in _FIGURES:
        figure, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), sharex=True)
        for axis, (panel, ylabel, extract) in zip(axes, panels):
            for flight in flights:
                t, values = extract(flight)
                drawstyle = "steps-post" if flight.label != "nominal" and name == "fig8_controls.png" else "default"
                axis.plot(t, values, label=flight.label, drawstyle=drawstyle, **styles.get(flight.label, {}))
            axis.set_title(panel, fontsize=10)
            axis.set_ylabel(ylabel)
            axis.grid(alpha=0.3)
        axes[-1].set_xlabel("time (s)")
        axes[0].legend(fontsize=8)
        figure.suptitle(title)
        figure.tight_layout()
        paths.append(directory / name)
        save_figure_atomically(figure, paths[-1])

    figure, axis = plt.subplots(figsize=(8, 4.5))
    for flight in flights:
        style = styles.get(flight.label, {})
        axis.plot(flight.tips[:, 0], flight.tips[:, 1], label=f"{flight.label}: tip", **style)
        axis.plot(flight.states[:, 0], flight.states[:, 1], label=f"{flight.label}: aircraft",
                  **{**style, "lw": 0.8, "alpha": 0.6})
    decorate_side_view(axis, target, "Tip path (and the aircraft's)")
    figure.tight_layout()
    paths.append(directory / "fig9_tip_path.png")
    save_figure_atomically(figure, paths[-1])
    return paths


# -- the results' tables ------------------------------------------------------------------------------------------

#: The paper's mesh continuation (its N = 30 -> 90).
PAPER_NODE_COUNTS = (30, 50, 70, 90)
#: The ours-vs-paper table: written by ``towcable solve`` (each ``--constraints`` its own column) and ``towcable track``.
COMPARISON_FILE = "paper_comparison.csv"
COMPARISON_COLUMNS = ("quantity", "ours_operational", "ours_paper_problem", "paper", "unit")
#: The column of each problem (``RendezvousSolution.constraints``).
PROBLEM_COLUMNS = {"operational": "ours_operational", "paper": "ours_paper_problem"}
_CONTINUATION = "one continuation (the best start's build + solve; the paper's: Pentium 4, DIRECT + SNOPT)"
#: The table's rows in order: (quantity, unit, the paper's figure as text, "" where it gives none).
COMPARISON_ROWS = (
    ("mesh continuation N", "", " ".join(map(str, PAPER_NODE_COUNTS))),
    ("final-time guesses", "s", ""),
    ("rendezvous time t_f", "s", f"{PAPER['final_time']:g}"),
    ("cost J (time + effort)", "", f"{PAPER['cost']:.7f}"),
    ("cost J: time", "", ""),
    ("cost J: effort", "", ""),
    ("re-integrated vs pseudospectral states, largest difference", "% of range",
     f"{PAPER['verification_error_percent']:g}"),
    ("re-integrated tip at t_f from the target", "m", ""),
    ("tip speed at touchdown", "m/s", ""),
    ("lowest aircraft altitude", "m", ""),
    ("lowest aircraft altitude, at", "s", ""),
    ("aircraft below the ground from", "s", ""),
    (_CONTINUATION, "s", f"{PAPER['solve_seconds']:g}"),
    ("the multi-start (every final-time guess)", "s", ""),
    ("open loop through the paper's two gusts: miss", "m", f"{PAPER['open_loop_miss']:g}"),
    ("LQR tracker (finite-horizon) through the paper's two gusts: miss", "m", f"{PAPER['lqr_miss']:g}"),
    ("LQR tracker (frozen-time) through the paper's two gusts: miss", "m", ""),
)
_QUANTITIES = tuple(row[0] for row in COMPARISON_ROWS)


def _best_start(solution) -> dict | None:
    successes = [start for start in solution.starts if start["success"]]
    return min(successes, key=lambda start: start["cost"]) if successes else None


def solve_comparison(solution, wall_seconds: float, check: dict | None = None) -> dict[str, str]:
    """Our values of the optimum's rows of :data:`COMPARISON_ROWS` (quantity -> text, as ``towcable solve`` prints
    them): ``wall_seconds`` the whole multi-start's, ``check`` :meth:`~baselines.solution.RendezvousSolution.verify`'s
    result (computed when None)."""
    check = solution.verify() if check is None else check
    altitude = solution.states[:, 1] - model.GROUND_HEIGHT
    lowest = int(np.argmin(altitude))
    # Below the ground: on the continuous trajectory (the nodes are seconds apart), the first sample under it.
    times = np.linspace(solution.initial_time, solution.final_time, 4001)
    heights = np.array([solution.state_at(t)[1] for t in times]) - model.GROUND_HEIGHT
    below = np.flatnonzero(heights < 0.0)
    best = _best_start(solution)
    speed = float(np.linalg.norm(model.tip_velocity(solution.states[-1], solution.params)))
    return {
        "mesh continuation N": " ".join(str(stage["node_count"]) for stage in solution.stages),
        "final-time guesses": " ".join(f"{start['final_time_guess']:g}" for start in solution.starts),
        "rendezvous time t_f": f"{solution.final_time:.2f}",
        "cost J (time + effort)": f"{solution.cost:.4f}",
        "cost J: time": f"{solution.cost_time:.4f}",
        "cost J: effort": f"{solution.cost_effort:.4f}",
        "re-integrated vs pseudospectral states, largest difference": f"{check['max_error_percent']:.4f}",
        "re-integrated tip at t_f from the target": f"{check['tip_miss']:.1e}",
        "tip speed at touchdown": f"{speed:.2f}",
        "lowest aircraft altitude": f"{altitude[lowest]:.1f}",
        "lowest aircraft altitude, at": f"{solution.times[lowest]:.2f}",
        "aircraft below the ground from": f"{times[below[0]]:.1f}" if below.size else "never",
        _CONTINUATION: "" if best is None else f"{best['wall_time']:.1f}",
        "the multi-start (every final-time guess)": f"{wall_seconds:.1f}",
    }


def track_comparison(flights: dict, mode: str = "finite-horizon") -> dict[str, str]:
    """Our values of the gust rows of :data:`COMPARISON_ROWS` from ``flights`` (``"open loop"`` and ``"LQR"``, each a
    :class:`Flight` through the paper's gusts; either may be absent), the LQR's ``mode`` its row's."""
    if mode not in ("finite-horizon", "frozen-time"):
        raise ValueError(f"mode must be 'finite-horizon' or 'frozen-time', got {mode!r}")
    rows = {"open loop": "open loop through the paper's two gusts: miss",
            "LQR": f"LQR tracker ({mode}) through the paper's two gusts: miss"}
    unknown = sorted(set(flights) - set(rows))
    if unknown:
        raise ValueError(f"flights must be labelled 'open loop' or 'LQR', got {unknown}")
    return {rows[label]: f"{flight.miss_distance:.2f}" for label, flight in flights.items()}


def read_comparison(path) -> dict[str, dict[str, str]]:
    """The table at ``path`` as quantity -> row (empty if there is no file)."""
    path = Path(path)
    if not path.exists():
        return {}
    with path.open(newline="") as handle:
        return {row["quantity"]: row for row in csv.DictReader(handle) if "quantity" in row}


def write_comparison(path, constraints: str, values: dict[str, str]) -> Path:
    """Set ``constraints``' column (:data:`PROBLEM_COLUMNS`) of the table at ``path`` to ``values``, keep the other
    values already there, write it atomically (rows, the paper's column and units from :data:`COMPARISON_ROWS`)."""
    if constraints not in PROBLEM_COLUMNS:
        raise ValueError(f"constraints must be one of {sorted(PROBLEM_COLUMNS)}, got {constraints!r}")
    unknown = sorted(set(values) - set(_QUANTITIES))
    if unknown:
        raise ValueError(f"unknown quantities {unknown}; the table's are {list(_QUANTITIES)}")
    kept = read_comparison(path)
    column = PROBLEM_COLUMNS[constraints]
    rows = []
    for quantity, unit, paper in COMPARISON_ROWS:
        old = kept.get(quantity, {})
        row = {name: old.get(name) or "" for name in PROBLEM_COLUMNS.values()}
        if quantity in values:
            row[column] = values[quantity]
        rows.append({"quantity": quantity, **row, "paper": paper, "unit": unit})
    write_rows_atomically(path, rows, COMPARISON_COLUMNS)
    return Path(path)


#: The random-gust table's rows: (label, :class:`~baselines.scenario_policies.ScenarioPolicy` kind, the optimum's
#: safety margin (m), the tracker's terminal tip weight). The paper's tracker has none (``P(t_f) = Q``).
TRACKER_VARIANTS = (
    ("open loop", "open-loop", 1.0, 0.0),
    ("the paper's LQR (P(t_f) = Q)", "lqr", 1.0, 0.0),
    ("the paper's LQR (P(t_f) = Q)", "lqr", 15.0, 0.0),
    ("LQR, terminal_tip_weight=1e5", "lqr", 15.0, 1e5),
    ("LQR, terminal_tip_weight=1e6", "lqr", 15.0, 1e6),
    ("LQR, terminal_tip_weight=1e6", "lqr", 30.0, 1e6),
    ("LQR, terminal_tip_weight=1e6", "lqr", 60.0, 1e6),
)
TRACKER_FILE = "tracker_random_gusts.csv"
TRACKER_COLUMNS = ("tracker", "kind", "safety_margin_m", "terminal_tip_weight", "seeds", "episodes", "successes",
                   "success_rate", "miss_median_m", "miss_p95_m", "touchdowns", "touchdown_mean_s", "aircraft_lag_s")


def random_gust_trackers(seeds, variants=None, env_kwargs: dict | None = None, report=None) -> list[dict]:
    """Each of ``variants`` (None: :data:`TRACKER_VARIANTS`) on the seeded random-gust episodes of
    ``CableRendezvous-v0`` (``env_kwargs`` over its defaults; ``gusts="random"``), one row each
    (:data:`TRACKER_COLUMNS`): success rate, median and 95th percentile of the miss (m: where the tip crossed the
    ground, else its distance at the end), the mean touchdown instant (s) of the episodes that touched down.
    ``report(row)`` is called as each row is done."""
    from baselines.scenario_policies import ScenarioPolicy

    seeds = [int(seed) for seed in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed, got none")
    kwargs = {**(env_kwargs or {}), "gusts": "random"}
    rows = []
    for label, kind, margin, tip_weight in TRACKER_VARIANTS if variants is None else variants:
        options = {"terminal_tip_weight": float(tip_weight)} if kind == "lqr" else {}
        if kind != "lqr" and tip_weight:
            raise ValueError(f"{label}: a terminal tip weight ({tip_weight:g}) needs kind 'lqr', got {kind!r}")
        policy = ScenarioPolicy(kind, safety_margin=margin, **options)
        success, miss, touchdown, lags = [], [], [], set()
        for seed in seeds:
            flight = fly(policy, label, gusts=None, env_kwargs=kwargs, seed=seed)
            info = flight.info
            success.append(bool(info["is_success"]))
            miss.append(float(info.get("miss_distance", info["distance_to_target"])))
            if info["termination_reason"] == "touchdown":
                touchdown.append(float(info["touchdown_time"]))
            lags.add(flight.aircraft_lag)
        row = {"tracker": label, "kind": kind, "safety_margin_m": float(margin),
               "terminal_tip_weight": float(tip_weight) if kind == "lqr" else "",
               "seeds": f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
               else " ".join(map(str, seeds)),
               "episodes": len(seeds), "successes": int(sum(success)), "success_rate": float(np.mean(success)),
               "miss_median_m": float(np.median(miss)), "miss_p95_m": float(np.percentile(miss, 95)),
               "touchdowns": len(touchdown), "touchdown_mean_s": float(np.mean(touchdown)) if touchdown else math.nan,
               "aircraft_lag_s": " ".join(" ".join(f"{value:g}" for value in lag) for lag in sorted(lags))}
        rows.append(row)
        if report is not None:
            report(row)
    return rows


def write_trackers(path, rows) -> Path:
    """:func:`random_gust_trackers`' rows as CSV at ``path``, atomically."""
    write_rows_atomically(path, rows, TRACKER_COLUMNS)
    return Path(path)
