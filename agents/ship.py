"""Keep finished runs in the repository and ship, per algorithm, the model selected on the evaluation seeds.

    python -m agents.ship runs/ppo_seed0 [runs/ppo_seed1 ...]    # record runs (any algorithm)
    python -m agents.ship --ship ppo runs/ppo_seed*              # ... and ship the best of them

Each run's ``run.json`` (its record: seed, budget, wall time, final figures on the test seeds)
and ``evaluations.csv`` (the learning curve on the evaluation seeds) are copied to
``agents/trained/runs/<run>/``, so that runs made at different times stay side by side (a record from
before ``final_eval_paired``, the RL phase against its pretrained start seed by seed, gets it from its
models flown again: :func:`pair_final_evaluations`); a
recorded run of another configuration under the same name (``towcable train`` names every run
``<algo>_seed<S>``: rename an any-start run's directory, e.g. ``ppo_anystart_seed0``) is
refused, never overwritten. ``--ship ALGO`` copies, among the given runs of that algorithm, the
``best_model.zip`` whose evaluation return (seeds 5000.., never the test seeds) was highest to
``agents/trained/<algo><suffix>.zip`` (:data:`SHIPPED_SUFFIX`: none for the rendezvous,
``_anystart``, ``_robust``, ``_delivery``; the runs must share one env id), with ``shipped_from``
and a ``label`` in its metadata
(:mod:`agents.loading`), and without its optimizers' moments (:func:`drop_optimizer_moments`: only resuming
training reads them, and a SAC's Adam moments doubled its file past the 5 MB a shipped agent may weigh; the run
directory keeps the whole model). ``agents/trained/learning_curves.png`` is redrawn from every
recorded run, and ``agents/trained/runs/summary.md`` tabulates them.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from towcable_env import ANY_START_ENV_ID, DELIVERY_ENV_ID, ENV_ID, ROBUST_ENV_ID
from towcable_env.files import copy_atomically, write_atomically, write_text_atomically
from agents.loading import read_metadata, update_metadata
from agents.curves import plot_learning_curves

TRAINED_DIR = Path(__file__).resolve().parent / "trained"
RUNS_DIR = TRAINED_DIR / "runs"
RUN_FILES = ("run.json", "evaluations.csv")
#: The shipped file of an env id's agents: ``agents/trained/<algo><suffix>.zip``.
SHIPPED_SUFFIX = {ENV_ID: "", ANY_START_ENV_ID: "_anystart", ROBUST_ENV_ID: "_robust", DELIVERY_ENV_ID: "_delivery"}
#: What makes two run records the same configuration's run (a record under a taken name must match these).
RUN_IDENTITY = ("algo", "seed", "env_id", "hyperparams_file")


def record_run(run_dir) -> Path:
    """Copy a finished run's record files to ``agents/trained/runs/<run name>/``."""
    run_dir = Path(run_dir)
    missing = [name for name in RUN_FILES if not (run_dir / name).exists()]
    if missing:
        raise FileNotFoundError(f"{run_dir} has no {', '.join(missing)} (not a finished towcable train run)")
    target = RUNS_DIR / run_dir.name
    if (target / "run.json").exists():
        kept, new = (json.loads(path.read_text()) for path in (target / "run.json", run_dir / "run.json"))
        differ = {key: (kept.get(key), new.get(key)) for key in RUN_IDENTITY if kept.get(key) != new.get(key)}
        if differ:
            named = ", ".join(f"{key}: kept {a!r}, new {b!r}" for key, (a, b) in differ.items())
            raise FileExistsError(f"{target} already records another run ({named}); rename {run_dir} after its "
                                  "configuration (e.g. ppo_anystart_seed0)")
    pair_final_evaluations(run_dir)
    target.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        copy_atomically(run_dir / name, target / name)
    return target


def pair_final_evaluations(run_dir) -> dict:
    """A pretrained run's record with ``final_eval_paired`` (:func:`agents.train.final_evaluation`: the RL phase's
    models against the pretrained one, seed by seed). A record from before it gets it from its models flown
    again on the same test seeds, ``run.json`` rewritten; ``ValueError`` if they no longer land as recorded.
    A record without a pretrained model's figures, or whose run directory no longer holds its models, is
    returned as it is (the summary shows no pairs for it)."""
    from agents.train import FINAL_MODELS, final_evaluation

    run_dir = Path(run_dir)
    record = json.loads((run_dir / "run.json").read_text())
    pretrained = record.get("final_eval_pretrained_model")
    kept = all((run_dir / f"{name}.zip").exists() for name in FINAL_MODELS if f"final_eval_{name}" in record)
    if pretrained is None or "final_eval_paired" in record or not kept:
        return record
    flown = final_evaluation(run_dir, int(pretrained["episodes"]), record["env_id"], record.get("env_kwargs"))
    changed = [f"{key}: {record[key]['successes']} recorded, {figures['successes']} now" for key, figures in
               flown.items() if key in record and figures["successes"] != record[key]["successes"]]
    if changed:
        raise ValueError(f"{run_dir}'s models no longer land as its run.json records ({'; '.join(changed)})")
    record["final_eval_paired"] = flown["final_eval_paired"]
    write_text_atomically(run_dir / "run.json", json.dumps(record, indent=2, default=str))
    return record


def drop_optimizer_moments(source, target) -> list[str]:
    """Copy the SB3 archive ``source`` to ``target`` with each ``*optimizer.pth`` member's per-parameter state
    (Adam's moments and step counts) emptied and its ``param_groups`` (learning rates, betas) kept; returns the
    members emptied. The weights are untouched: the copy acts exactly as the source, and a resumed training starts
    its optimizer afresh, as Adam does on its first step."""
    import torch

    emptied = []
    with zipfile.ZipFile(source) as archive, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for info in archive.infolist():
            data = archive.read(info.filename)
            if info.filename.endswith("optimizer.pth"):
                state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
                buffer = io.BytesIO()
                torch.save({**state, "state": {}}, buffer)
                data = buffer.getvalue()
                emptied.append(info.filename)
            copy.writestr(info, data)
    return emptied


def ship(run_dirs, algo: str) -> Path:
    """The best ``best_model.zip`` of the ``algo`` runs among ``run_dirs`` as ``agents/trained/<algo>.zip``."""
    candidates = []
    for run_dir in map(Path, run_dirs):
        source = run_dir / "best_model.zip"
        metadata = read_metadata(source) if source.exists() else None
        if metadata is not None and metadata.get("algo") == algo:
            candidates.append((float(metadata["best_mean_reward"]), source, metadata))
    if not candidates:
        raise FileNotFoundError(f"no {algo} best_model.zip saved by towcable train among {list(map(str, run_dirs))}")
    env_ids = sorted({str(c[2].get("env_id", ENV_ID)) for c in candidates})
    if len(env_ids) != 1:
        raise ValueError(f"the {algo} runs to ship from were trained on different env ids {env_ids}: ship each apart")
    if env_ids[0] not in SHIPPED_SUFFIX:
        raise ValueError(f"no shipped file for agents of {env_ids[0]!r}; the env ids shipped: {list(SHIPPED_SUFFIX)}")
    _, source, metadata = max(candidates, key=lambda c: c[0])
    run_record = source.parent / "run.json"
    final = json.loads(run_record.read_text()) if run_record.exists() else {}
    kind = " (residual)" if metadata.get("residual") else ""
    changes = {key: final[key] for key in ("wall_time_s", "timesteps_done", "steps_per_s", "demonstrations")
               if key in final}
    changes.update({"shipped_from": str(source), "label": f"{algo.upper()}{kind}",
                    "selected_among": [str(c[1]) for c in candidates]})
    target = TRAINED_DIR / f"{algo}{SHIPPED_SUFFIX[env_ids[0]]}.zip"

    def write(temporary: Path):
        emptied = drop_optimizer_moments(source, temporary)
        update_metadata(temporary, {**changes, "optimizer_moments_dropped": emptied})

    write_atomically(target, write)
    return target


def summary_table(runs_dir=RUNS_DIR) -> str:
    """Markdown: each recorded run's budget, its pretrained and its selected model's figures on the test seeds,
    then, per configuration (the run's name without ``_seed<S>``), the mean and standard deviation over the seeds."""
    lines = ["| run | env steps of RL | wall (min) | pretrained: success | selected: success (95 % CI) | "
             "selected against pretrained: gained / lost (McNemar p) | selected at step | miss median / p95 (m) | "
             "touchdown (s) | cost J |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    by_algo: dict[str, dict[str, list[float]]] = {}
    for run in sorted(Path(runs_dir).glob("*/run.json")):
        record = json.loads(run.read_text())
        selected = record.get("final_eval_best_model") or record.get("final_eval_model")
        if not selected:
            continue
        pretrained = record.get("final_eval_pretrained_model")
        # One group per configuration: the run's name without its seed (ppo_seed0, ppo_paper_expert_seed0, ...).
        rates = by_algo.setdefault(run.parent.name.rsplit("_seed", 1)[0], {"pretrained": [], "selected": []})
        rates["selected"].append(selected["success_rate"])
        if pretrained:
            rates["pretrained"].append(pretrained["success_rate"])
        evaluations = np.genfromtxt(run.parent / "evaluations.csv", delimiter=",", names=True, ndmin=1)
        at = int(evaluations["timesteps"][int(np.argmax(evaluations["mean_reward"]))])
        paired = record.get("final_eval_paired", {}).get("best_model" if "final_eval_best_model" in record
                                                          else "model")
        against = (f"+{paired['policy_only']} / -{paired['reference_only']} ({paired['mcnemar_p']:.2g})" if paired
                   else "-")
        lines.append(f"| {run.parent.name} | {record['timesteps_done']:,} | {record['wall_time_s'] / 60:.1f} | "
                     + (f"{100 * pretrained['success_rate']:.1f} % | " if pretrained else "- | ")
                     + f"{100 * selected['success_rate']:.1f} % [{100 * selected['success_ci_low']:.0f}, "
                     f"{100 * selected['success_ci_high']:.0f}] | {against} | {at:,} | {selected['miss_median_m']:.2f} / "
                     f"{selected['miss_p95_m']:.2f} | {selected['rendezvous_time_mean_s']:.2f} | "
                     f"{selected['cost_J_mean']:.3f} |")

    def spread(values):
        if not values:
            return "-"
        return f"{100 * np.mean(values):.1f} ± {100 * (np.std(values, ddof=1) if len(values) > 1 else 0.0):.1f} %"

    for algo, rates in sorted(by_algo.items()):
        lines.append(f"| **{algo}, mean ± std over {len(rates['selected'])} seeds** | | | "
                     f"**{spread(rates['pretrained'])}** | **{spread(rates['selected'])}** | | | | | |")
    return "\n".join(lines)


def main(argv) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.ship", description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run directories of towcable train")
    parser.add_argument("--ship", choices=("ppo", "sac", "tqc"), help="also ship the best of these runs of this algorithm")
    args = parser.parse_args(argv)
    for run_dir in args.runs:
        print(f"recorded {record_run(run_dir)}")
    if args.ship:
        print(f"shipped {ship(args.runs, args.ship)}")
    recorded = sorted(path.parent for path in RUNS_DIR.glob("*/evaluations.csv"))
    print(f"wrote {plot_learning_curves(recorded, TRAINED_DIR / 'learning_curves.png')}")
    table = summary_table()
    write_text_atomically(RUNS_DIR / "summary.md", table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
