"""Copy a run's best model (chosen on the eval seeds 5000.., not the test seeds) into ``agents/trained/``.

    python -m agents.ship runs/ppo_seed0 ppo [runs/sac_seed0 sac ...]

Writes ``agents/trained/<name>.zip``, ``<name>.json`` (config, seed, budget, figures),
``<name>.vecnormalize.npz``, ``<name>_evaluations.npz`` and ``learning_curves.png`` (all runs given).
"""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from agents.compare import TRAINED_DIR
from agents.train import plot_learning_curves, sidecar_paths


def ship(run_dir, name: str, which: str = "best_model") -> Path:
    run_dir = Path(run_dir)
    source = run_dir / f"{which}.zip"
    if not source.exists():
        raise FileNotFoundError(f"no {source}")
    target = TRAINED_DIR / f"{name}.zip"
    TRAINED_DIR.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, target)
    (src_json, src_norm), (dst_json, dst_norm) = sidecar_paths(source), sidecar_paths(target)
    config = json.loads(src_json.read_text())
    final = json.loads((run_dir / "model.json").read_text()) if (run_dir / "model.json").exists() else {}
    for key in ("wall_time_s", "timesteps_done", "steps_per_s", "max_minutes"):
        if key in final:
            config.setdefault(key, final[key])
    config.update({"shipped_from": str(source), "label": f"{name.upper()} (residual)"})
    dst_json.write_text(json.dumps(config, indent=2, default=str))
    if src_norm.exists():
        shutil.copyfile(src_norm, dst_norm)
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
