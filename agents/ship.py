"""Copy a run's best model (chosen on the eval seeds 5000.., not the test seeds) into ``agents/trained/``.

    python -m agents.ship runs/ppo_seed0 ppo [runs/sac_seed0 sac ...]

Writes ``agents/trained/<name>.zip`` (self-contained: its ``towcable.json`` gets the run's
wall time and budget, ``shipped_from`` and a ``label``; see :mod:`agents.loading`),
``<name>_evaluations.npz`` and ``learning_curves.png`` (all runs given).
"""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from agents.compare import TRAINED_DIR
from agents.loading import read_metadata, update_metadata
from agents.train import plot_learning_curves


def ship(run_dir, name: str, which: str = "best_model") -> Path:
    """``<run_dir>/<which>.zip`` as ``agents/trained/<name>.zip`` with the run's record in its metadata."""
    run_dir = Path(run_dir)
    source = run_dir / f"{which}.zip"
    if not source.exists():
        raise FileNotFoundError(f"no {source}")
    metadata = read_metadata(source)
    if metadata is None:
        raise ValueError(f"{source} has no towcable.json member (not saved by towcable train)")
    run_record = run_dir / "run.json"
    final = json.loads(run_record.read_text()) if run_record.exists() else {}
    changes = {key: final[key] for key in ("wall_time_s", "timesteps_done", "steps_per_s", "max_minutes")
               if key in final and key not in metadata}
    kind = " (residual)" if metadata.get("residual") else ""
    changes.update({"shipped_from": str(source), "label": f"{name.upper()}{kind}"})
    target = TRAINED_DIR / f"{name}.zip"
    TRAINED_DIR.mkdir(parents=True, exist_ok=True)
    temporary = target.with_name(f".{target.name}.shipping.zip")
    try:
        shutil.copyfile(source, temporary)
        update_metadata(temporary, changes)
        temporary.replace(target)
    finally:
        temporary.unlink(missing_ok=True)
    if (run_dir / "evaluations.npz").exists():
        shutil.copyfile(run_dir / "evaluations.npz", TRAINED_DIR / f"{name}_evaluations.npz")
    return target


def main(argv) -> int:
    pairs = list(zip(argv[0::2], argv[1::2]))
    for run_dir, name in pairs:
        print(f"shipped {ship(run_dir, name)}")
    print(f"wrote {plot_learning_curves([run for run, _ in pairs], TRAINED_DIR / 'learning_curves.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
