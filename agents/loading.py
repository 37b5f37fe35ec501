"""Saved agents: one self-contained SB3 ``.zip`` per model, loaded as a policy on raw observations.

A model file is stable-baselines3's archive (``model.save``) with two members of ours:

* ``towcable.json`` (:data:`METADATA_MEMBER`): what acting needs besides the weights,
  ``algo`` (:data:`ALGORITHMS`), ``residual`` (bool) and, for a residual on the LQR tracker
  (:mod:`agents.residual`), ``residual_scale``, ``lqr_safety_margin`` and
  ``lqr_terminal_tip_weight``; ``observation_normalization``: the name of the statistics
  member or null; ``env_id``, the environment it was trained on (one of
  :data:`agents.env_ids.ENV_IDS`; absent in older files: CableRendezvous-v0) and
  ``env_kwargs``, its keyword arguments in training (absent: the id's defaults), both in
  the run record (seed, budget, hyperparameters, figures); ``observation_history``: null, or the
  frames of the history the model observes (:mod:`towcable_env.wrappers`; the loaded policy keeps
  each episode's, :mod:`agents.history`);
* ``towcable_vecnormalize.npz`` (:data:`NORMALIZATION_MEMBER`): ``VecNormalize``'s
  statistics as arrays (``np.savez``, read with ``allow_pickle=False``).

SB3 reads only its own members (``data``, ``*.pth``) and ignores ours, so a file loads
in plain SB3 too. Both are data, never pickles of our objects. Files are written
atomically (a temporary file beside the target, then ``os.replace``).

:func:`load_agent` returns a :class:`~agents.residual.ResidualAgentPolicy` (``predict``
as SB3's, batched or single; ``residual`` tells which kind). A model without our
metadata member loads as a plain, unnormalized model only when nothing marks it
otherwise: legacy sidecar files beside it (``X.json``, ``X.vecnormalize.npz``; embed them
once with ``python -m agents.loading embed-sidecars X.zip``) or an rl-baselines3-zoo run's
``config.yml`` naming an ``env_wrapper`` or ``normalize`` raise ``ValueError``.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import sys
import zipfile
from pathlib import Path

import numpy as np

from towcable_env import ENV_ID  # what a model without an env_id was trained on
from towcable_env.files import write_atomically

__all__ = ["METADATA_MEMBER", "NORMALIZATION_MEMBER", "ALGORITHMS", "OFF_POLICY_ALGORITHMS", "RECURRENT_ALGORITHMS",
           "algorithm_class", "save_agent", "read_metadata", "model_env", "model_sha256", "update_metadata",
           "embed_sidecars", "load_agent", "vecnormalize_arrays", "save_vecnormalize", "load_vecnormalize",
           "obs_normalizer", "obs_normalizer_from_file"]

METADATA_MEMBER = "towcable.json"
NORMALIZATION_MEMBER = "towcable_vecnormalize.npz"
FORMAT = "towcable-agent"
FORMAT_VERSION = 1
#: The algorithms by rl-baselines3-zoo's names: SB3's PPO and SAC, sb3-contrib's TQC (SAC with a distributional
#: critic whose top quantiles are dropped: Kuznetsov et al. 2020) and RecurrentPPO (an LSTM policy).
ALGORITHMS = ("ppo", "sac", "tqc", "ppo_lstm")
#: The off-policy algorithms (a replay buffer, an actor and critics): SAC and TQC.
OFF_POLICY_ALGORITHMS = ("sac", "tqc")
#: The algorithms whose policy keeps a recurrent state (SB3's ``predict(observation, state, episode_start)``).
RECURRENT_ALGORITHMS = ("ppo_lstm",)


def algorithm_class(algo: str):
    """The SB3 class of ``algo`` (:data:`ALGORITHMS`)."""
    if algo not in ALGORITHMS:
        raise ValueError(f"algo must be one of {list(ALGORITHMS)}, got {algo!r}")
    if algo in ("ppo_lstm", "tqc"):
        from sb3_contrib import TQC, RecurrentPPO

        return {"ppo_lstm": RecurrentPPO, "tqc": TQC}[algo]
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


# -- VecNormalize statistics as data ----------------------------------------------------------------------------
def vecnormalize_arrays(vec_normalize) -> dict[str, np.ndarray]:
    """``obs_rms``, ``ret_rms`` and the settings of a ``VecNormalize`` as named arrays."""
    return {
        "obs_mean": np.asarray(vec_normalize.obs_rms.mean), "obs_var": np.asarray(vec_normalize.obs_rms.var),
        "obs_count": np.array(vec_normalize.obs_rms.count),
        "ret_mean": np.array(vec_normalize.ret_rms.mean), "ret_var": np.array(vec_normalize.ret_rms.var),
        "ret_count": np.array(vec_normalize.ret_rms.count),
        "clip_obs": np.array(vec_normalize.clip_obs), "clip_reward": np.array(vec_normalize.clip_reward),
        "gamma": np.array(vec_normalize.gamma), "epsilon": np.array(vec_normalize.epsilon),
        "norm_obs": np.array(vec_normalize.norm_obs), "norm_reward": np.array(vec_normalize.norm_reward),
    }


def _npz_bytes(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _read_npz(source) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` (a path or bytes), no pickles."""
    handle = io.BytesIO(source) if isinstance(source, bytes) else source
    with np.load(handle, allow_pickle=False) as data:
        return {key: data[key].copy() for key in data.files}


def save_vecnormalize(vec_normalize, path) -> None:
    """The statistics of a ``VecNormalize`` as a standalone ``.npz`` file (see :func:`vecnormalize_arrays`)."""
    np.savez(path, **vecnormalize_arrays(vec_normalize))


def load_vecnormalize(source, venv):
    """A fresh ``VecNormalize`` over ``venv`` with the statistics of ``source`` (a ``.npz`` path or arrays).

    ``training=False`` and raw rewards (``norm_reward=False``).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    data = source if isinstance(source, dict) else _read_npz(source)
    normalize = VecNormalize(venv, training=False, norm_obs=bool(data["norm_obs"]), norm_reward=False,
                             clip_obs=float(data["clip_obs"]), clip_reward=float(data["clip_reward"]),
                             gamma=float(data["gamma"]), epsilon=float(data["epsilon"]))
    normalize.obs_rms.mean, normalize.obs_rms.var = data["obs_mean"].copy(), data["obs_var"].copy()
    normalize.obs_rms.count = float(data["obs_count"])
    normalize.ret_rms.mean, normalize.ret_rms.var = float(data["ret_mean"]), float(data["ret_var"])
    normalize.ret_rms.count = float(data["ret_count"])
    return normalize


def obs_normalizer(arrays: dict):
    """A function raw observations -> normalized ones (as ``VecNormalize.normalize_obs``), None without ``norm_obs``."""
    if not bool(arrays["norm_obs"]):
        return None
    mean, var = arrays["obs_mean"].copy(), arrays["obs_var"].copy()
    clip, eps = float(arrays["clip_obs"]), float(arrays["epsilon"])
    return lambda obs: np.clip((obs - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)


def obs_normalizer_from_file(path):
    """:func:`obs_normalizer` from a standalone ``.npz`` of :func:`save_vecnormalize`."""
    return obs_normalizer(_read_npz(path))


# -- archives ----------------------------------------------------------------------------------------------------
def _metadata_bytes(metadata: dict) -> bytes:
    return json.dumps(metadata, indent=2, default=str).encode()


def _check_settings(metadata, where) -> dict:
    """The acting settings of a metadata dict, checked; ``ValueError`` naming ``where`` and the bad entry."""
    if not isinstance(metadata, dict):
        raise ValueError(f"{where}: {METADATA_MEMBER} must be a JSON object, got {type(metadata).__name__}")
    algo = metadata.get("algo")
    if algo not in ALGORITHMS:
        raise ValueError(f"{where}: {METADATA_MEMBER} 'algo' must be one of {list(ALGORITHMS)}, got {algo!r}")
    residual = metadata.get("residual")
    if not isinstance(residual, bool):
        raise ValueError(f"{where}: {METADATA_MEMBER} 'residual' must be true or false, got {residual!r}")
    settings = {"algo": algo, "residual": residual}
    from agents.env_ids import ENV_IDS

    env_id = metadata.get("env_id", ENV_ID)
    if env_id not in ENV_IDS:
        raise ValueError(f"{where}: {METADATA_MEMBER} 'env_id' must be one of {list(ENV_IDS)}, got {env_id!r}")
    settings["env_id"] = env_id
    if residual:
        for key, low, strict in (("residual_scale", 0.0, True), ("lqr_safety_margin", 0.0, False),
                                 ("lqr_terminal_tip_weight", 0.0, False)):
            value = metadata.get(key)
            bad = (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
                   or value < low or (strict and value == low))
            if bad:
                allowed = f"a finite number {'>' if strict else '>='} {low:g}"
                raise ValueError(f"{where}: a residual model needs {METADATA_MEMBER} {key!r}: {allowed}, got {value!r}")
            settings[key] = float(value)
    normalization = metadata.get("observation_normalization")
    if normalization not in (None, NORMALIZATION_MEMBER):
        raise ValueError(f"{where}: {METADATA_MEMBER} 'observation_normalization' must be null or "
                         f"{NORMALIZATION_MEMBER!r}, got {normalization!r}")
    settings["observation_normalization"] = normalization
    history = metadata.get("observation_history")
    if history is not None and (isinstance(history, bool) or not isinstance(history, int) or history < 1):
        raise ValueError(f"{where}: {METADATA_MEMBER} 'observation_history' must be null or an integer >= 1 (the "
                         f"frames of towcable_env.wrappers.observation_history), got {history!r}")
    settings["observation_history"] = history
    return settings


def save_agent(model, path, metadata: dict, vec_normalize=None) -> Path:
    """``model.save`` to ``path`` with ``metadata`` (and ``vec_normalize``'s statistics) inside, atomically.

    ``metadata`` must hold ``algo`` and ``residual`` (and, for a residual, ``residual_scale``,
    ``lqr_safety_margin``, ``lqr_terminal_tip_weight``); ``format``, ``format_version``,
    ``observation_normalization`` and ``observation_shape`` are filled in.
    """
    path = Path(path)
    metadata = {"format": FORMAT, "format_version": FORMAT_VERSION, **metadata,
                "observation_normalization": NORMALIZATION_MEMBER if vec_normalize is not None else None,
                "observation_shape": list(model.observation_space.shape)}
    _check_settings(metadata, path)

    def write(temporary: Path):
        model.save(temporary)
        with zipfile.ZipFile(temporary, "a", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(METADATA_MEMBER, _metadata_bytes(metadata))
            if vec_normalize is not None:
                archive.writestr(NORMALIZATION_MEMBER, _npz_bytes(vecnormalize_arrays(vec_normalize)))

    write_atomically(path, write, suffix=".zip")
    return path


def _rewrite_members(path: Path, members: dict) -> None:
    """Replace (bytes) or drop (None) ``members`` of the archive ``path``, keeping every other member, atomically."""

    def write(temporary: Path):
        with zipfile.ZipFile(path) as source, zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as target:
            for info in source.infolist():
                if info.filename not in members:
                    target.writestr(info, source.read(info.filename))
            for name, data in members.items():
                if data is not None:
                    target.writestr(name, data)

    write_atomically(path, write)


def _open_model_archive(path) -> Path:
    """``path`` (``.zip`` added if needed) checked to be an SB3 archive: ``FileNotFoundError`` / ``ValueError``."""
    path = Path(path)
    if not path.exists() and path.suffix != ".zip" and path.with_name(path.name + ".zip").exists():
        path = path.with_name(path.name + ".zip")
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a stable-baselines3 model (not a .zip archive)")
    with zipfile.ZipFile(path) as archive:
        if "data" not in archive.namelist():
            raise ValueError(f"{path} is not a stable-baselines3 model (no 'data' member in the archive)")
    return path


def read_metadata(path) -> dict | None:
    """The ``towcable.json`` member of a model file as a dict, None if it has none; ``ValueError`` if unreadable."""
    path = _open_model_archive(path)
    with zipfile.ZipFile(path) as archive:
        if METADATA_MEMBER not in archive.namelist():
            return None
        try:
            metadata = json.loads(archive.read(METADATA_MEMBER).decode())
        except (ValueError, UnicodeDecodeError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path}: its {METADATA_MEMBER} member is unreadable ({error})") from error
    if not isinstance(metadata, dict):
        raise ValueError(f"{path}: its {METADATA_MEMBER} member must be a JSON object, got {type(metadata).__name__}")
    return metadata


def model_env(metadata: dict | None, where="a model") -> tuple[str, dict]:
    """The env id and keyword arguments a model was trained with, from its metadata: ``env_id`` (absent, or no
    metadata: CableRendezvous-v0) and ``env_kwargs`` (absent: none, the id's registered defaults); ``ValueError``
    naming ``where`` if either is malformed."""
    from agents.env_ids import check_env_id

    metadata = metadata or {}
    env_id = check_env_id(metadata.get("env_id", ENV_ID), f"{where}: {METADATA_MEMBER} 'env_id'")
    env_kwargs = metadata.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{where}: {METADATA_MEMBER} 'env_kwargs' must be a JSON object or null, got {env_kwargs!r}")
    return env_id, dict(env_kwargs)


def model_sha256(path) -> str:
    """The SHA-256 of a model file's bytes (hex): what identifies the trained agent, whatever its name."""
    return hashlib.sha256(_open_model_archive(path).read_bytes()).hexdigest()


def update_metadata(path, changes: dict) -> dict:
    """Merge ``changes`` into a model file's ``towcable.json`` (rewritten atomically); returns the new metadata."""
    path = _open_model_archive(path)
    metadata = read_metadata(path)
    if metadata is None:
        raise ValueError(f"{path} has no {METADATA_MEMBER} member to update (not saved by agents.loading.save_agent)")
    metadata = {**metadata, **changes}
    _check_settings(metadata, path)
    _rewrite_members(path, {METADATA_MEMBER: _metadata_bytes(metadata)})
    return metadata


# -- legacy sidecars and zoo runs --------------------------------------------------------------------------------
def sidecar_paths(model_path) -> tuple[Path, Path]:
    """The legacy sidecars beside ``X.zip``: (``X.json``, ``X.vecnormalize.npz``)."""
    model_path = Path(model_path)
    stem = model_path.with_suffix("") if model_path.suffix == ".zip" else model_path
    return stem.with_name(stem.name + ".json"), stem.with_name(stem.name + ".vecnormalize.npz")


def embed_sidecars(path, remove: bool = False) -> dict:
    """One-off conversion: move a legacy model's ``X.json`` / ``X.vecnormalize.npz`` into its archive.

    Returns the metadata written; ``remove`` deletes the sidecars afterwards.
    """
    path = _open_model_archive(path)
    config_path, norm_path = sidecar_paths(path)
    if not config_path.is_file():
        raise FileNotFoundError(f"no legacy sidecar {config_path} beside {path}")
    try:
        config = json.loads(config_path.read_text())
    except ValueError as error:
        raise ValueError(f"{config_path} is not valid JSON ({error})") from error
    if not isinstance(config, dict):
        raise ValueError(f"{config_path} must hold a JSON object")
    members: dict = {}
    if norm_path.is_file():
        members[NORMALIZATION_MEMBER] = _npz_bytes(_read_npz(norm_path))
    metadata = {"format": FORMAT, "format_version": FORMAT_VERSION, **config,
                "residual": bool(config.get("residual", False)),
                "observation_normalization": NORMALIZATION_MEMBER if members else None,
                "embedded_from": [p.name for p in (config_path, norm_path) if p.is_file()]}
    _check_settings(metadata, config_path)
    members[METADATA_MEMBER] = _metadata_bytes(metadata)
    _rewrite_members(path, members)
    if remove:
        for sidecar in (config_path, norm_path):
            sidecar.unlink(missing_ok=True)
    return metadata


def _zoo_config_marks(path: Path) -> list[str]:
    """What a zoo run's ``config.yml`` beside ``path`` sets that acting needs (env_wrapper, normalize)."""
    from agents.env_ids import ENV_IDS

    config = next((path.parent / env_id / "config.yml" for env_id in ENV_IDS
                   if (path.parent / env_id / "config.yml").is_file()), None)
    if config is None:
        return []
    import yaml

    class Loader(yaml.SafeLoader):
        """Safe YAML plus the zoo's ``OrderedDict`` tag, read as a list of pairs (data only)."""

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
                           lambda loader, node: loader.construct_sequence(node, deep=True))
    try:
        data = yaml.load(config.read_text(), Loader=Loader)  # noqa: S506 (a SafeLoader subclass)
        pairs = data[0] if isinstance(data, list) and len(data) == 1 and isinstance(data[0], list) else data
        settings = dict(pairs) if not isinstance(pairs, dict) else pairs
    except (yaml.YAMLError, TypeError, ValueError, IndexError):
        return [f"an unreadable {config}"]
    return [f"{key} in {config}" for key in ("env_wrapper", "normalize", "frame_stack") if settings.get(key)]


# -- loading -----------------------------------------------------------------------------------------------------
def _sb3_custom_objects(path: Path) -> dict:
    """What to hand SB3's ``load`` in place of stored values it would misread.

    SB3 saves the replay buffer class it chose itself (``NStepReplayBuffer`` for ``n_steps > 1``, its
    ``n_steps`` and ``gamma`` already in ``replay_buffer_kwargs``) and, loading, takes it for one the user
    passed: it warns that ``n_steps`` is ignored, though the buffer it builds is the same n-step one. Handing
    back None, the constructor's default, lets SB3 make that choice again, without the false warning.
    """
    from stable_baselines3.common.buffers import NStepReplayBuffer
    from stable_baselines3.common.save_util import json_to_data

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (KeyError, ValueError, OSError, zipfile.BadZipFile):
        return {}  # not SB3's archive: its load reports that
    if not isinstance(data, dict) or "replay_buffer_class" not in data:
        return {}  # an on-policy model (PPO): no replay buffer
    stored = json_to_data(json.dumps({"replay_buffer_class": data["replay_buffer_class"]})).get("replay_buffer_class")
    if stored is NStepReplayBuffer and isinstance(data.get("n_steps"), int) and data["n_steps"] > 1:
        return {"replay_buffer_class": None}
    return {}


def _load_sb3(path: Path, algos):
    errors = []
    for algo in algos:
        try:
            return algorithm_class(algo).load(path, device="cpu", custom_objects=_sb3_custom_objects(path))
        except Exception as error:  # SB3 raises many kinds for a foreign archive
            errors.append(f"{algo}: {type(error).__name__}: {error}")
    raise ValueError(f"{path} is not a loadable stable-baselines3 {'/'.join(a.upper() for a in algos)} model "
                     f"({'; '.join(errors)})")


def load_agent(path, label: str | None = None):
    """A saved PPO/SAC model (plain or residual) as a policy on raw observations.

    Returns a :class:`~agents.residual.ResidualAgentPolicy` with SB3's
    ``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``
    (one observation or a batch), a boolean ``residual``, the env it was trained in (``env_id``,
    ``env_kwargs``: :func:`model_env`, which :func:`agents.episodes.run_episodes` flies it in) and the
    file's ``model_sha256``. ``FileNotFoundError`` if ``path`` does not exist; ``ValueError``
    naming the file if it is not an SB3 PPO/SAC model, its ``towcable.json`` is unreadable or
    incomplete, or it has none but something marks it residual or normalized (see the module's
    docstring).
    """
    from agents import residual as residual_module

    path = _open_model_archive(path)
    metadata = read_metadata(path)
    if metadata is None:
        legacy = [p for p in sidecar_paths(path) if p.exists()]
        zoo = _zoo_config_marks(path)
        if legacy or zoo:
            hints = []
            if legacy:
                hints.append(f"embed the sidecars once with `python -m agents.loading embed-sidecars {path}`")
            if zoo:
                hints.append("an rl-baselines3-zoo run keeps its VecNormalize statistics in vecnormalize.pkl, a "
                             "pickle, which load_agent does not read; train it with `towcable train` instead")
            raise ValueError(f"{path} has no {METADATA_MEMBER} member, but "
                             f"{', '.join([f'the legacy sidecar {p}' for p in legacy] + zoo)} may mark it residual "
                             f"or normalized; refusing to load it as a plain model ({'; '.join(hints)})")
        settings = {"residual": False, "observation_normalization": None, "observation_history": None}
        model = _load_sb3(path, ALGORITHMS)
    else:
        settings = _check_settings(metadata, path)
        model = _load_sb3(path, (settings["algo"],))
    normalizer = None
    if settings["observation_normalization"] is not None:
        with zipfile.ZipFile(path) as archive:
            if NORMALIZATION_MEMBER not in archive.namelist():
                raise ValueError(f"{path}: {METADATA_MEMBER} names {NORMALIZATION_MEMBER}, which the archive lacks")
            try:
                arrays = _read_npz(archive.read(NORMALIZATION_MEMBER))
                normalizer = obs_normalizer(arrays)
            except (ValueError, KeyError, OSError, zipfile.BadZipFile) as error:
                raise ValueError(f"{path}: its {NORMALIZATION_MEMBER} member is unreadable ({error})") from error
    label = label or (metadata or {}).get("label") or path.stem
    env_id, env_kwargs = model_env(metadata, path)
    source = {"metadata": metadata, "env_id": env_id, "env_kwargs": env_kwargs, "model_sha256": model_sha256(path),
              "history_length": settings["observation_history"],
              "recurrent": settings.get("algo") in RECURRENT_ALGORITHMS}
    if not settings["residual"]:
        return residual_module.ResidualAgentPolicy(model, obs_normalizer=normalizer, label=label, **source)
    margin, tip_weight = settings["lqr_safety_margin"], settings["lqr_terminal_tip_weight"]
    return residual_module.ResidualAgentPolicy(
        model, base_policy=residual_module.lqr_policy(margin, tip_weight), scale=settings["residual_scale"],
        obs_normalizer=normalizer, label=label, safety_margin=margin, terminal_tip_weight=tip_weight, **source)


def main(argv) -> int:
    """``embed-sidecars X.zip [...] [--keep]``: the one-off conversion; ``show X.zip``: print the metadata."""
    if len(argv) >= 2 and argv[0] == "embed-sidecars":
        keep = "--keep" in argv
        for name in (a for a in argv[1:] if a != "--keep"):
            metadata = embed_sidecars(name, remove=not keep)
            print(f"{name}: embedded {', '.join(metadata['embedded_from'])}"
                  f"{'' if keep else ' (sidecars removed)'}; residual={metadata['residual']}")
        return 0
    if len(argv) == 2 and argv[0] == "show":
        print(json.dumps(read_metadata(argv[1]), indent=2))
        return 0
    print("usage: python -m agents.loading embed-sidecars MODEL.zip [...] [--keep] | show MODEL.zip", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
