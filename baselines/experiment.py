"""The paper's experiment: the optimum, flown through the two gusts open loop and tracked.

:func:`fly` runs any policy with an SB3 model's ``predict`` through
``CableRendezvous-v0`` and records its trajectory; :func:`plot_paper_figures`
draws the paper's Figures 3 to 9 (nominal, open loop with gusts, closed loop
with gusts). The CLI's ``towcable solve`` and ``towcable track`` call these.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np

import towcable_env  # noqa: F401  (registers the environment)
from towcable_env import model

#: The paper's aircraft: pushed by the gusts instantly (docs/model.md), as its experiment is reproduced.
PAPER_AIRCRAFT_LAG = (0.0, 0.0)
#: The paper's published figures (Sgarioto and Trivailo, IFAC 2005).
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
    """One episode: times (k+1,), SI states (k+1, 10), SI controls (k, 3), tips (k+1, 2) and the last info."""

    label: str
    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    tips: np.ndarray
    info: dict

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
    env.close()
    return Flight(label, np.array(times), np.array(states), np.array(controls), np.array(tips), info)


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
        figure.savefig(paths[-1], dpi=110)
        plt.close(figure)

    figure, axis = plt.subplots(figsize=(8, 4.5))
    for flight in flights:
        style = styles.get(flight.label, {})
        axis.plot(flight.tips[:, 0], flight.tips[:, 1], label=f"{flight.label}: tip", **style)
        axis.plot(flight.states[:, 0], flight.states[:, 1], label=f"{flight.label}: aircraft",
                  **{**style, "lw": 0.8, "alpha": 0.6})
    decorate_side_view(axis, target, "Tip path (and the aircraft's)")
    figure.tight_layout()
    paths.append(directory / "fig9_tip_path.png")
    figure.savefig(paths[-1], dpi=110)
    plt.close(figure)
    return paths
