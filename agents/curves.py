"""Learning curves: a run's ``evaluations.csv`` read back, and the success rate plotted against env steps
and against wall time, one line per run, a row of panels per env id, a colour per configuration."""
from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

import numpy as np

from towcable_env.files import save_figure_atomically

__all__ = ["read_evaluations", "run_family", "plot_learning_curves", "EVAL_SEED"]

#: The first evaluation seed of ``towcable train`` (the curves' y axis says so).
EVAL_SEED = 5000


def read_evaluations(run_dir) -> dict[str, np.ndarray]:
    """A run's ``evaluations.csv`` (timesteps, wall_time_s, success_rate, mean_reward) as arrays."""
    path = Path(run_dir) / "evaluations.csv"
    rows = np.genfromtxt(path, delimiter=",", names=True, dtype=float, ndmin=1)
    return {name: np.asarray(rows[name]) for name in rows.dtype.names}


def run_family(name: str) -> str:
    """A run's name without its seed (``ppo_anystart_seed2`` -> ``ppo_anystart``): the runs of one configuration."""
    return re.sub(r"_seed\d+$", "", name)


def _env_id(run_dir: Path) -> str:
    path = run_dir / "run.json"
    return json.loads(path.read_text()).get("env_id", "") if path.exists() else ""


def plot_learning_curves(run_dirs, output) -> Path:
    """Evaluation success rate against env steps and against wall time (``evaluations.csv``): a row of two panels
    per env id the runs trained on (their ``run.json``), a colour per configuration (:func:`run_family`), a thin
    line per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, dict[str, list[Path]]] = {}
    for run_dir in map(Path, run_dirs):
        if (run_dir / "evaluations.csv").exists():
            groups.setdefault(_env_id(run_dir), {}).setdefault(run_family(run_dir.name), []).append(run_dir)
    figure, axes = plt.subplots(max(len(groups), 1), 2, figsize=(11, 3.4 * max(len(groups), 1)), sharey=True,
                                squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (env_id, families), (ax_steps, ax_wall) in zip(sorted(groups.items()), axes):
        for colour, (family, members) in zip(itertools.cycle(colours), sorted(families.items())):
            for index, run_dir in enumerate(sorted(members)):
                data = read_evaluations(run_dir)
                label = f"{family} ({len(members)} seed{'s' if len(members) > 1 else ''})" if index == 0 else None
                for axis, x in ((ax_steps, data["timesteps"]), (ax_wall, data["wall_time_s"] / 60.0)):
                    axis.plot(x, 100 * data["success_rate"], color=colour, lw=1.2, alpha=0.8, marker=".", ms=3,
                              label=label)
        if env_id:
            ax_steps.set_title(env_id, fontsize=10, loc="left")
        ax_steps.legend(fontsize=7, loc="lower right")
    for ax_steps, ax_wall in axes:
        ax_steps.set_ylabel(f"success, evaluation seeds {EVAL_SEED}.. (%)", fontsize=9)
        for axis in (ax_steps, ax_wall):
            axis.grid(alpha=0.3)
    axes[-1][0].set_xlabel("env steps of RL (0: the pretrained policy)")
    axes[-1][1].set_xlabel("wall time since the run's start, demonstrations included (min)")
    figure.tight_layout()
    return save_figure_atomically(figure, output, dpi=100)
