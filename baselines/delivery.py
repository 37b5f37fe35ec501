"""The soft delivery's price: the optimum against the limit on the tip's touchdown speed.

The paper's rendezvous ends with the link and reel rates at zero, so the tip crosses
the ground at the aircraft's speed (a fly-through). A delivery bounds the tip's
ground-frame speed at touchdown instead (docs/model.md, "Soft delivery";
``solve_rendezvous(touchdown="soft")``). :func:`touchdown_tradeoff` solves the
calm-air optimum for a ladder of limits (cached by
:func:`baselines.optimum_cache.nominal_optimum`), :func:`plot_tradeoff` draws J and
t_f against the limit and the fly-through and 5 m/s manoeuvres side by side.
:func:`delivery_baselines` flies the baselines about the 5 m/s optimum in
``CableDelivery-v0`` on seeded episodes: open loop, the paper's LQR tracker, the LQR
tracker with terminal tip weights, and soft NMPC.

    towcable delivery                      # the ladder, CSV and figure
    towcable delivery --episodes 50        # and the baselines on seeds 1000..1049 and the paper's gusts
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from baselines.optimum_cache import nominal_optimum
from baselines.solution import RendezvousSolution
from towcable_env import DELIVERY_ENV_ID, model  # DELIVERY_ENV_ID: the delivery task's env id
from towcable_env.delivery_env import DELIVERY_SPEED_LIMIT
from towcable_env.files import csv_text, save_figure_atomically, write_text_atomically

__all__ = ["TRADEOFF_LIMITS", "touchdown_tradeoff", "tradeoff_row", "tradeoff_csv", "plot_tradeoff", "write_tradeoff",
           "delivery_policies", "delivery_baselines", "summarize", "rows_csv"]

#: The first seed of the delivery's evaluation episodes (compare's test seeds).
FIRST_SEED = 1000
#: The tuned tracker's terminal weights on the tip's position and velocity (non-dimensional).
TUNED_TIP_WEIGHTS = (1e6, 1e4)

#: The limits (m/s) of the issue's ladder, from CableDelivery-v0's (whose optimum the baselines then fly);
#: ``math.inf``: the rates free, the speed too.
TRADEOFF_LIMITS = (DELIVERY_SPEED_LIMIT, 10.0, 15.0, 20.0, 30.0, 50.0, math.inf)
FIELDS = ("touchdown", "limit_m_s", "cost_J", "final_time_s", "cost_time", "cost_effort", "touchdown_speed_m_s",
          "max_cable_m", "max_climb_m", "reintegration_error_percent")


def tradeoff_row(solution: RendezvousSolution, limit: float | None) -> dict:
    """One solution's figures: cost, touchdown time and speed, longest cable, highest climb, re-integration error."""
    final = solution.states[-1]
    return {
        "touchdown": solution.touchdown,
        "limit_m_s": "" if limit is None else limit,
        "cost_J": solution.cost,
        "final_time_s": solution.final_time,
        "cost_time": solution.cost_time,
        "cost_effort": solution.cost_effort,
        "touchdown_speed_m_s": float(np.linalg.norm(model.tip_velocity(final, solution.params))),
        "max_cable_m": float(solution.states[:, 4].max()),
        "max_climb_m": float(solution.states[:, 1].max() - solution.initial_state[1]),
        "reintegration_error_percent": solution.verify()["max_error_percent"],
    }


def touchdown_tradeoff(limits=TRADEOFF_LIMITS, processes: int | None = None, progress: bool = True):
    """The fly-through optimum and the soft one at each of ``limits`` (m/s): ``(rows, solutions)``.

    ``rows`` are :func:`tradeoff_row` dicts, fly-through first; ``solutions`` the
    :class:`~baselines.solution.RendezvousSolution` of each (``processes`` solve a soft
    problem's five starts side by side; every optimum is cached).
    """
    limits = tuple(limits)
    if not limits:
        raise ValueError("limits must name at least one touchdown-speed limit (m/s, or math.inf)")
    solutions = [nominal_optimum()]
    for limit in tqdm(limits, desc="soft optima", disable=not progress):
        solutions.append(nominal_optimum(touchdown="soft", max_touchdown_speed=limit, processes=processes))
    rows = [tradeoff_row(solution, limit) for solution, limit in zip(solutions, (None, *limits))]
    return rows, solutions


def rows_csv(rows, fields) -> str:
    """Dict rows as CSV text in ``fields``' order, floats to 7 significant digits (the README's tables)."""
    return csv_text(rows, fields, float_format="{:.7g}".format)


def tradeoff_csv(rows) -> str:
    """The rows as CSV text (``FIELDS``' order)."""
    return rows_csv(rows, FIELDS)


def _sampled(solution: RendezvousSolution, samples: int = 600):
    times = np.linspace(solution.initial_time, solution.final_time, samples)
    states = solution.state_at(times)
    return times, states, model.tip_position(states, solution.params), model.tip_velocity(states, solution.params)


def plot_tradeoff(rows, solutions, path, compared: int = 1) -> Path:
    """The figure: J and t_f against the limit; the fly-through and ``solutions[compared]`` (paths, speeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    soft = [row for row in rows if row["touchdown"] == "soft"]
    finite = [row for row in soft if math.isfinite(row["limit_m_s"])]
    free = [row for row in soft if not math.isfinite(row["limit_m_s"])]
    fly_through = rows[0]
    figure, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    ax = axes[0, 0]
    limits = [row["limit_m_s"] for row in finite]
    ax.plot(limits, [row["cost_J"] for row in finite], "o-", color="tab:blue", label="soft, J")
    ax.axhline(fly_through["cost_J"], color="black", ls="--", label=f"fly-through J {fly_through['cost_J']:.3f} "
               f"(tip at {fly_through['touchdown_speed_m_s']:.0f} m/s)")
    for row in free:
        ax.axhline(row["cost_J"], color="tab:green", ls=":", label=f"rates free, no limit: J {row['cost_J']:.3f} "
                   f"(tip at {row['touchdown_speed_m_s']:.0f} m/s)")
    ax.set_xlabel("touchdown-speed limit (m/s)")
    ax.set_ylabel("cost J")
    twin = ax.twinx()
    twin.plot(limits, [row["final_time_s"] for row in finite], "s--", color="tab:orange", label="soft, t_f")
    twin.set_ylabel("touchdown time t_f (s)", color="tab:orange")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("the price of a gentle touchdown")

    # The two flights, each sampled once for the three panels: (times, states, tips, tip velocities).
    pair = ((_sampled(solutions[0]), "fly-through", "black"),
            (_sampled(solutions[compared]), f"soft, {rows[compared]['limit_m_s']:g} m/s", "tab:blue"))
    ax = axes[0, 1]
    for (_, states, tips, _), label, color in pair:
        ax.plot(states[:, 0], states[:, 1] - model.GROUND_HEIGHT, color=color, label=f"{label}: aircraft")
        ax.plot(tips[:, 0], tips[:, 1] - model.GROUND_HEIGHT, color=color, ls="--", label=f"{label}: tip")
        for k in np.linspace(0, len(states) - 1, 7).astype(int):  # the cable at a few instants
            points = np.array([states[k, :2], model.joint_position(states[k]), tips[k]])
            ax.plot(points[:, 0], points[:, 1] - model.GROUND_HEIGHT, color=color, lw=0.6, alpha=0.5)
    ax.plot(*(solutions[0].target - [0.0, model.GROUND_HEIGHT]), "rx", ms=10, label="target")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("height above the ground (m)")
    ax.legend(fontsize=8)
    ax.set_title("the two manoeuvres (cable drawn at seven instants)")

    ax = axes[1, 0]
    for (times, states, _, tip_velocity), label, color in pair:
        ax.plot(times, np.hypot(states[:, 5], states[:, 6]), color=color, label=f"{label}: aircraft")
        ax.plot(times, np.linalg.norm(tip_velocity, axis=1), color=color, ls="--", label=f"{label}: tip")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("ground speed (m/s)")
    ax.legend(fontsize=8)
    ax.set_title("speeds")

    ax = axes[1, 1]
    for (times, states, _, _), label, color in pair:
        ax.plot(times, states[:, 4], color=color, label=f"{label}: upper link l")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("upper link length l (m)")
    ax.legend(fontsize=8)
    ax.set_title("the reel")
    figure.tight_layout()
    return save_figure_atomically(figure, path)


def write_tradeoff(rows, solutions, directory) -> list[Path]:
    """``delivery_tradeoff.csv`` and ``delivery_tradeoff.png`` in ``directory`` (atomically for the CSV)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    csv_path = directory / "delivery_tradeoff.csv"
    write_text_atomically(csv_path, tradeoff_csv(rows))
    return [csv_path, plot_tradeoff(rows, solutions, directory / "delivery_tradeoff.png")]


# ---------------------------------------------------------------------------
# The baselines, flown in CableDelivery-v0


def delivery_policies(solution: RendezvousSolution, nmpc: bool = True,
                      max_touchdown_speed: float = DELIVERY_SPEED_LIMIT) -> dict:
    """Label -> policy about the soft ``solution``: open loop, the paper's LQR, the tuned LQR and (``nmpc``) soft NMPC."""
    from baselines.lqr import LQRPolicy
    from baselines.mpc import NMPCPolicy
    from baselines.policies import OpenLoopPolicy

    if solution.touchdown != "soft":
        raise ValueError(f"delivery baselines fly a soft optimum, got a {solution.touchdown!r} one")
    tip, velocity = TUNED_TIP_WEIGHTS
    policies = {
        "open loop": OpenLoopPolicy(solution),
        "LQR (paper's Q, R)": LQRPolicy(solution),
        "LQR, tip weights": LQRPolicy(solution, terminal_tip_weight=tip, terminal_tip_velocity_weight=velocity),
    }
    if nmpc:
        policies["NMPC (soft)"] = NMPCPolicy(touchdown="soft", max_touchdown_speed=max_touchdown_speed,
                                             nominal=solution)
    return policies


def delivery_baselines(policies: dict, seeds, *, paper: bool = True, progress: bool = True, **env_kwargs) -> list[dict]:
    """Every policy on the paper's gusts (seed -1 in the rows, if ``paper``) and on ``seeds`` of random gusts.

    One row per policy and episode: success, miss (m), touchdown speed (m/s, NaN without a
    touchdown), cost J, end time (s), how it ended, wall time (s).
    """
    import time

    from baselines.experiment import fly

    env_kwargs = {"gusts": "random", **env_kwargs}  # CableDelivery-v0's own gusts, the paper's by reset option
    episodes = [(-1, "paper")] if paper else []
    episodes += [(int(seed), None) for seed in seeds]
    rows = []
    bar = tqdm(total=len(policies) * len(episodes), desc="delivery episodes", disable=not progress)
    for label, policy in policies.items():
        for seed, gusts in episodes:
            started = time.perf_counter()
            info = fly(policy, label, gusts=gusts, env_kwargs=env_kwargs, seed=max(seed, 0),
                       env_id=DELIVERY_ENV_ID).info
            rows.append({"policy": label, "seed": seed, "success": bool(info["is_success"]),
                         "miss_m": float(info.get("miss_distance", math.nan)),
                         "touchdown_speed_m_s": float(info.get("touchdown_speed", math.nan)),
                         "cost_J": float(info["cost_J"]), "end_s": float(info["time"]),
                         "end": info["termination_reason"], "wall_s": time.perf_counter() - started})
            bar.update()
    bar.close()
    return rows


def summarize(rows) -> list[dict]:
    """Per policy, on the random-gust episodes: success rate with its 95 % Clopper-Pearson interval, miss and
    touchdown-speed percentiles, mean J of the successes, mean wall time; and the paper-gust episode's figures."""
    from scipy.stats import binomtest

    summary = []
    for label in dict.fromkeys(row["policy"] for row in rows):
        mine = [row for row in rows if row["policy"] == label and row["seed"] >= 0]
        paper = next((row for row in rows if row["policy"] == label and row["seed"] < 0), None)
        successes = sum(row["success"] for row in mine)
        entry = {"policy": label, "episodes": len(mine)}
        if mine:
            interval = binomtest(successes, len(mine)).proportion_ci(0.95)
            speeds = np.array([row["touchdown_speed_m_s"] for row in mine])
            entry.update(success_rate=successes / len(mine), success_low=interval.low, success_high=interval.high,
                         median_miss_m=float(np.median([row["miss_m"] for row in mine])),
                         p95_miss_m=float(np.percentile([row["miss_m"] for row in mine], 95)),
                         median_speed_m_s=float(np.nanmedian(speeds)) if np.isfinite(speeds).any() else math.nan,
                         p95_speed_m_s=float(np.nanpercentile(speeds, 95)) if np.isfinite(speeds).any() else math.nan,
                         mean_J_successes=(float(np.mean([row["cost_J"] for row in mine if row["success"]]))
                                           if successes else math.nan),
                         wall_s_per_episode=float(np.mean([row["wall_s"] for row in mine])))
        if paper is not None:
            entry.update(paper_success=paper["success"], paper_miss_m=paper["miss_m"],
                         paper_speed_m_s=paper["touchdown_speed_m_s"], paper_end=paper["end"])
        summary.append(entry)
    return summary
