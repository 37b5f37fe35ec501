"""The callbacks of ``towcable train``, each a stable-baselines3 ``BaseCallback``.

* :class:`SeededEvalCallback`: SB3's ``EvalCallback`` on the same seeded episodes each
  time, once before the first step too, writing ``evaluations.csv``;
* :class:`SaveBest`: the best model saved self-contained (the evaluation's
  ``callback_on_new_best``);
* :class:`Checkpoints`: self-contained checkpoints every so many steps;
* :class:`ActorWarmup`: the policy frozen while the value function learns its returns;
* :class:`WallClockLimit`: training stopped a wall time after the run's start.

``save(path, extra_metadata)`` is the run's own saver (:func:`agents.loading.save_agent`
with the run's record).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from towcable_env.files import write_text_atomically

__all__ = ["EVALUATION_COLUMNS", "SeededEvalCallback", "SaveBest", "Checkpoints", "ActorWarmup", "WallClockLimit",
           "write_csv_atomically"]

#: The columns of a run's ``evaluations.csv``.
EVALUATION_COLUMNS = ["timesteps", "wall_time_s", "success_rate", "mean_reward"]


def write_csv_atomically(path: Path, header: list[str], rows: list[list]) -> None:
    write_text_atomically(path, "\n".join(",".join(str(v) for v in row) for row in [header, *rows]) + "\n")


class SaveBest(BaseCallback):
    """Saves ``path`` (self-contained, by ``save``) when the evaluation finds a new best."""

    def __init__(self, save, path: Path):
        super().__init__()
        self.save, self.path = save, Path(path)

    def _on_step(self) -> bool:
        self.save(self.path, {"best_mean_reward": float(self.parent.best_mean_reward),
                              "timesteps_at_save": int(self.num_timesteps)})
        return True


class SeededEvalCallback(EvalCallback):
    """``EvalCallback`` that re-seeds its env with ``seed`` before every evaluation (the same episodes each
    time), evaluates once before the first step too (a pretrained policy is a candidate for the best
    model), and writes ``csv_path`` (:data:`EVALUATION_COLUMNS`; wall time since ``run_started``)."""

    def __init__(self, eval_env, *, seed: int, csv_path: Path, run_started: float, **kwargs):
        super().__init__(eval_env, **kwargs)
        self.seed, self.csv_path, self.run_started = seed, Path(csv_path), run_started

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self.rows = []
        self._on_step()  # n_calls is 0: an evaluation of the starting policy

    def _on_step(self) -> bool:
        evaluate = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluate:
            self.eval_env.seed(self.seed)
        result = super()._on_step()
        if evaluate:
            success = float(np.mean(self._is_success_buffer)) if self._is_success_buffer else float("nan")
            self.rows.append([self.num_timesteps, round(time.perf_counter() - self.run_started, 2), success,
                              self.last_mean_reward])
            write_csv_atomically(self.csv_path, EVALUATION_COLUMNS, self.rows)
        return result


class Checkpoints(BaseCallback):
    """``<directory>/<algo>_<steps>_steps.zip`` every ``every_calls`` calls, self-contained (by ``save``)."""

    def __init__(self, every_calls: int, save, directory: Path, algo: str):
        super().__init__()
        self.every_calls, self.save, self.directory, self.algo = every_calls, save, Path(directory), algo

    def _on_step(self) -> bool:
        if self.n_calls % self.every_calls == 0:
            self.save(self.directory / f"{self.algo}_{self.num_timesteps}_steps.zip",
                      {"timesteps_at_save": int(self.num_timesteps)})
        return True


class WallClockLimit(BaseCallback):
    """Stops training ``max_minutes`` after ``run_started`` (``time.perf_counter()``); the model is then saved
    as usual."""

    def __init__(self, run_started: float, max_minutes: float):
        super().__init__()
        self.run_started, self.max_minutes = run_started, max_minutes

    def _on_step(self) -> bool:
        return time.perf_counter() - self.run_started < 60.0 * self.max_minutes


class ActorWarmup(BaseCallback):
    """Freezes the policy for the first ``steps`` env steps: the critic or value function learns the
    pretrained policy's returns before the policy follows its gradients."""

    def __init__(self, steps: int):
        super().__init__()
        self.steps = steps

    def _on_training_start(self) -> None:
        from agents.demonstrations import policy_parameters

        self.parameters = policy_parameters(self.model)
        self.frozen = self.steps > 0
        for parameter in self.parameters:
            parameter.requires_grad_(not self.frozen)

    def _on_step(self) -> bool:
        if self.frozen and self.num_timesteps >= self.steps:
            for parameter in self.parameters:
                parameter.requires_grad_(True)
            self.frozen = False
        return True
