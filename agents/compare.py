"""Every policy through one loop, on one seeded scenario set.

    towcable compare [--episodes 100] [--model PATH ...] [--output-dir outputs/compare]

Scenarios: the paper's two gusts (``reset`` option ``gusts="paper"``), no gusts
(``"none"``) and ``episodes`` random-gust episodes (the default gusts), episode ``i``
seeded ``seed + i`` (default 1000..1099, the episodes a single env reset with those
seeds gives). Policies: the open-loop optimum, the LQR tracker, the LQR tracker on the optimum solved
with a 30 m safety margin and a terminal tip weight (the residual agents' base), the shipped agents
(``agents/trained/ppo.zip``, ``sac.zip``, if present) and any model file given.
All episodes of a scenario run in one native vector env, every policy's
``predict`` called on the whole batch of running episodes.

Per policy and scenario: success rate, miss distance (mean, median, 95th
percentile; at touchdown or the episode's end), rendezvous time (mean touchdown
time, over the episodes that touched down), control effort (the integral of the
squared normalized action, ``sum |a|^2 dt``, s), the paper's cost J
(``info["cost_J"]``) and wall time per decision (µs per observation, from the
batched ``predict`` calls). Output: a Markdown table on the terminal,
``comparison.csv``, ``comparison.md``, ``tip_paths_paper.png`` and
``miss_distribution.png`` in the output directory.
"""
from __future__ import annotations

import csv
import dataclasses
import time
from pathlib import Path

import numpy as np

import towcable_env  # noqa: F401
from baselines.experiment import decorate_side_view
from towcable_env import model as cable_model

TRAINED_DIR = Path(__file__).resolve().parent / "trained"
# The residual agents' base tracker: the optimum solved 30 m above the pull-out floor,
# tracked with a terminal tip weight (baselines.lqr.LQRTracker).
MARGIN_LQR = 30.0
TIP_WEIGHT_LQR = 1e6
SHIPPED = (("PPO (residual)", "ppo.zip"), ("SAC (residual)", "sac.zip"))
COLUMNS = ("policy", "scenario", "episodes", "success_rate", "miss_mean_m", "miss_median_m", "miss_p95_m",
           "rendezvous_time_mean_s", "touchdowns", "effort_mean_s", "cost_J_mean", "decision_us")


@dataclasses.dataclass
class EpisodeResults:
    """The end of every episode of one policy on one scenario set."""

    policy: str
    scenario: str
    success: np.ndarray
    miss: np.ndarray
    end_time: np.ndarray
    touchdown: np.ndarray
    effort: np.ndarray
    cost_J: np.ndarray
    decision_seconds: float
    decisions: int
    reasons: list
    tips: list | None = None

    def summary(self) -> dict:
        miss = self.miss[np.isfinite(self.miss)]
        touch = self.end_time[self.touchdown]
        nan = float("nan")
        return {
            "policy": self.policy, "scenario": self.scenario, "episodes": int(self.success.size),
            "success_rate": float(self.success.mean()),
            "miss_mean_m": float(miss.mean()) if miss.size else nan,
            "miss_median_m": float(np.median(miss)) if miss.size else nan,
            "miss_p95_m": float(np.percentile(miss, 95)) if miss.size else nan,
            "rendezvous_time_mean_s": float(touch.mean()) if touch.size else nan,
            "touchdowns": int(self.touchdown.sum()),
            "effort_mean_s": float(self.effort.mean()),
            "cost_J_mean": float(self.cost_J.mean()),
            "decision_us": 1e6 * self.decision_seconds / max(self.decisions, 1),
        }


def run_episodes(policy, seeds, options=None, env_kwargs=None, label="policy", scenario="random",
                 record_tips=False, progress=None, max_episode_steps=600) -> EpisodeResults:
    """Run one episode per seed, all in one native vector env; ``policy.predict`` on the running batch."""
    from towcable_env.vector_env import CableRendezvousVectorEnv

    n = len(seeds)
    env = CableRendezvousVectorEnv(num_envs=n, max_episode_steps=max_episode_steps, **(env_kwargs or {}))
    obs, info = env.reset(seed=[int(s) for s in seeds], options=options)
    dt = env.config.control_period if hasattr(env.config, "control_period") else 0.1
    active = np.ones(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    miss = np.full(n, np.nan)
    end_time = np.zeros(n)
    touchdown = np.zeros(n, dtype=bool)
    effort = np.zeros(n)
    cost = np.zeros(n)
    reasons = [""] * n
    tips = [[info["tip_position"][i].copy()] for i in range(n)] if record_tips else None
    decision_seconds, decisions = 0.0, 0
    actions = np.zeros((n, 3), dtype=np.float64)
    while active.any():
        rows = np.flatnonzero(active)
        started = time.perf_counter()
        action, _ = policy.predict(obs[rows], deterministic=True)
        decision_seconds += time.perf_counter() - started
        decisions += rows.size
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(rows.size, 3), -1.0, 1.0)
        actions[:] = 0.0
        actions[rows] = action
        obs, _, terminated, truncated, info = env.step(actions)
        effort[rows] += (action ** 2).sum(axis=1) * dt
        if record_tips:
            for i in rows:
                tips[i].append(info["tip_position"][i].copy())
        ended = rows[(terminated | truncated)[rows]]
        for i in ended:
            success[i] = bool(info["is_success"][i])
            if info["_miss_distance"][i]:
                miss[i] = float(info["miss_distance"][i])
            else:
                miss[i] = float(info["distance_to_target"][i])
            end_time[i] = float(info["time"][i])
            reasons[i] = str(info["termination_reason"][i]) or "time limit"
            touchdown[i] = reasons[i] == "touchdown"
            cost[i] = float(info["cost_J"][i])
        active[ended] = False
        if progress is not None and len(ended):
            progress.update(len(ended))
    env.close()
    return EpisodeResults(label, scenario, success, miss, end_time, touchdown, effort, cost, decision_seconds,
                          decisions, reasons, [np.array(t) for t in tips] if record_tips else None)


def default_policies(models=(), include_shipped=True, include_margin_lqr=None) -> list[tuple[str, object]]:
    """(label, policy): open loop, LQR, the residual agents' base LQR, the shipped agents present, then each model file.

    A model file that is missing raises ``FileNotFoundError``, one that is not a model ``ValueError``.
    ``include_margin_lqr`` defaults to ``include_shipped``.
    """
    if include_margin_lqr is None:
        include_margin_lqr = include_shipped
    from agents.residual import load_solution, lqr_policy
    from agents.train import load_agent
    from baselines.policies import OpenLoopPolicy

    solution = load_solution()
    policies = [("open loop", OpenLoopPolicy(solution)), ("LQR", lqr_policy())]
    if include_margin_lqr:
        policies.append((f"LQR ({MARGIN_LQR:g} m margin, tip weight {TIP_WEIGHT_LQR:g})",
                         lqr_policy(MARGIN_LQR, TIP_WEIGHT_LQR)))
    if include_shipped:
        for label, name in SHIPPED:
            if (TRAINED_DIR / name).exists():
                policies.append((label, load_agent(TRAINED_DIR / name, label=label)))
    for path in models:
        policies.append((Path(path).stem, load_agent(path)))
    return policies


def compare(policies, episodes: int = 100, seed: int = 1000, output_dir="outputs/compare", progress: bool = True,
            plots: bool = True) -> list[dict]:
    """Run ``policies`` [(label, policy)] on the scenario set; write CSV/Markdown/plots; return the rows."""
    from tqdm.auto import tqdm

    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    scenarios = [("paper gusts", [0], {"gusts": "paper"}), ("no gusts", [0], {"gusts": "none"})]
    if episodes > 0:
        scenarios.append((f"random gusts (seeds {seed}..{seed + episodes - 1})", list(range(seed, seed + episodes)),
                          None))
    total = len(policies) * sum(len(s) for _, s, _ in scenarios)
    bar = tqdm(total=total, desc="episodes", unit="ep", disable=not progress)
    results: list[EpisodeResults] = []
    try:
        for label, policy in policies:
            for name, seeds, options in scenarios:
                results.append(run_episodes(policy, seeds, options, label=label, scenario=name,
                                            record_tips=name == "paper gusts", progress=bar))
    finally:
        bar.close()
    rows = [r.summary() for r in results]
    write_csv(rows, output_dir / "comparison.csv")
    table = markdown_table(rows)
    (output_dir / "comparison.md").write_text(table + "\n")
    print(table)
    if plots:
        plot_tip_paths([r for r in results if r.scenario == "paper gusts"], output_dir / "tip_paths_paper.png")
        plot_miss_distribution([r for r in results if r.scenario.startswith("random")],
                               output_dir / "miss_distribution.png")
    return rows


def write_csv(rows, path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def markdown_table(rows) -> str:
    header = ("policy", "scenario", "episodes", "success", "miss mean (m)", "median (m)", "p95 (m)",
              "rendezvous time (s)", "effort (s)", "cost J", "µs/decision")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join([
            r["policy"], r["scenario"], str(r["episodes"]), f"{100 * r['success_rate']:.0f} %",
            f"{r['miss_mean_m']:.2f}", f"{r['miss_median_m']:.2f}", f"{r['miss_p95_m']:.2f}",
            f"{r['rendezvous_time_mean_s']:.2f}", f"{r['effort_mean_s']:.2f}", f"{r['cost_J_mean']:.3f}",
            f"{r['decision_us']:.1f}"]) + " |")
    return "\n".join(lines)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_tip_paths(results, path) -> None:
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(8, 4.5))
    for result in results:
        tips = result.tips[0]
        axis.plot(tips[:, 0], tips[:, 1], label=f"{result.policy} (miss {result.miss[0]:.1f} m)")
    decorate_side_view(axis, cable_model.TARGET_POSITION, "Tip paths, the paper's two gusts")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_miss_distribution(results, path) -> None:
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(7, 4.5))
    for result in results:
        miss = np.sort(np.where(np.isfinite(result.miss), result.miss, 1e4))
        axis.step(np.maximum(miss, 1e-2), np.arange(1, miss.size + 1) / miss.size, where="post",
                  label=f"{result.policy} ({100 * result.success.mean():.0f} % success)")
    axis.axvline(5.0, color="grey", ls="--", lw=1, label="capture radius 5 m")
    axis.set_xscale("log")
    axis.set_xlabel("miss distance (m)")
    axis.set_ylabel("fraction of episodes")
    axis.set_title(results[0].scenario if results else "miss distance")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(args) -> int:
    policies = default_policies(args.model or (), include_shipped=not args.no_shipped)
    compare(policies, episodes=args.episodes, seed=args.seed, output_dir=args.output_dir,
            progress=not args.no_progress_bar)
    print(f"\nwrote {Path(args.output_dir) / 'comparison.csv'}, comparison.md, tip_paths_paper.png, "
          "miss_distribution.png")
    return 0
