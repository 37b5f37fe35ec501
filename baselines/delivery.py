"""The soft delivery's price: the optimum against the limit on the tip's touchdown speed.

The paper's rendezvous ends with the link and reel rates at zero, so the tip crosses
the ground at the aircraft's speed (a fly-through). A delivery bounds the tip's
ground-frame speed at touchdown instead (docs/model.md, "Soft delivery";
``solve_rendezvous(touchdown="soft")``). :func:`touchdown_tradeoff` solves the
calm-air optimum for a ladder of limits (cached by
:func:`baselines.optimum_cache.nominal_optimum`), :func:`plot_tradeoff` draws J and
t_f against the limit and the fly-through and 5 m/s manoeuvres side by side.

    towcable delivery                      # the ladder, CSV and figure
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from baselines.optimum_cache import nominal_optimum
from baselines.solution import RendezvousSolution
from towcable_env import model
from towcable_env.files import write_text_atomically

__all__ = ["TRADEOFF_LIMITS", "touchdown_tradeoff", "tradeoff_row", "tradeoff_csv", "plot_tradeoff", "write_tradeoff"]

#: The limits (m/s) of the issue's ladder; ``math.inf``: the rates free, the speed too.
TRADEOFF_LIMITS = (5.0, 10.0, 15.0, 20.0, 30.0, 50.0, math.inf)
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


def tradeoff_csv(rows) -> str:
    """The rows as CSV text (``FIELDS``' order)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({key: (f"{value:.7g}" if isinstance(value, float) else value) for key, value in row.items()})
    return buffer.getvalue()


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

    pair = ((solutions[0], "fly-through", "black"),
            (solutions[compared], f"soft, {rows[compared]['limit_m_s']:g} m/s", "tab:blue"))
    ax = axes[0, 1]
    for solution, label, color in pair:
        _, states, tips, _ = _sampled(solution)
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
    for solution, label, color in pair:
        times, states, _, tip_velocity = _sampled(solution)
        ax.plot(times, np.hypot(states[:, 5], states[:, 6]), color=color, label=f"{label}: aircraft")
        ax.plot(times, np.linalg.norm(tip_velocity, axis=1), color=color, ls="--", label=f"{label}: tip")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("ground speed (m/s)")
    ax.legend(fontsize=8)
    ax.set_title("speeds")

    ax = axes[1, 1]
    for solution, label, color in pair:
        times, states, _, _ = _sampled(solution)
        ax.plot(times, states[:, 4], color=color, label=f"{label}: upper link l")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("upper link length l (m)")
    ax.legend(fontsize=8)
    ax.set_title("the reel")
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def write_tradeoff(rows, solutions, directory) -> list[Path]:
    """``delivery_tradeoff.csv`` and ``delivery_tradeoff.png`` in ``directory`` (atomically for the CSV)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    csv_path = directory / "delivery_tradeoff.csv"
    write_text_atomically(csv_path, tradeoff_csv(rows))
    return [csv_path, plot_tradeoff(rows, solutions, directory / "delivery_tradeoff.png")]
