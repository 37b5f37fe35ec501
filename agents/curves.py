"""Learning curves: a run's ``evaluations.csv`` read back, and the success rate plotted against env steps
and against wall time, one line per run."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from towcable_env.files import save_figure_atomically

__all__ = ["read_evaluations", "plot_learning_curves", "EVAL_SEED"]

#: The first evaluation seed of ``towcable train`` (the curves' y axis says so).
EVAL_SEED = 5000


def read_evaluations(run_dir) -> dict[str, np.ndarray]:
    """A run's ``evaluations.csv`` (timesteps, wall_time_s, success_rate, mean_reward) as arrays."""
    path = Path(run_dir) / "evaluations.csv"
    rows = np.genfromtxt(path, delimiter=",", names=True, dtype=float, ndmin=1)
    return {name: np.asarray(rows[name]) for name in rows.dtype.names}


def plot_learning_curves(run_dirs, output) -> Path:
    """Evaluation success rate against env steps and against wall time, one line per run (``evaluations.csv``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (ax_steps, ax_wall) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for run_dir in run_dirs:
        run_dir = Path(run_dir)
        if not (run_dir / "evaluations.csv").exists():
            continue
        data = read_evaluations(run_dir)
        ax_steps.plot(data["timesteps"], 100 * data["success_rate"], marker=".", label=run_dir.name)
        ax_wall.plot(data["wall_time_s"] / 60.0, 100 * data["success_rate"], marker=".", label=run_dir.name)
    ax_steps.set_xlabel("env steps of RL (0: the pretrained policy)")
    ax_wall.set_xlabel("wall time since the run's start, demonstrations included (min)")
    ax_steps.set_ylabel(f"success on the evaluation seeds {EVAL_SEED}.. (%)")
    for axis in (ax_steps, ax_wall):
        axis.grid(alpha=0.3)
        if axis.get_legend_handles_labels()[0]:
            axis.legend(fontsize=8)
    figure.tight_layout()
    return save_figure_atomically(figure, output, dpi=100)
