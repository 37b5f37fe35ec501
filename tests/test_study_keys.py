"""The robustness study's keys (agents.study_keys): what a kept cell's key hashes, and what it leaves out."""
import json
from pathlib import Path

from agents import robustness, study_keys

TRAINED = Path(study_keys.__file__).resolve().parent / "trained"


def test_sources_of_a_policy_are_its_import_closure():
    """A policy's key hashes the env, the runner and the project modules its own module imports (lazily too),
    so that adding another baseline does not make its kept rows stale; and nothing it imports is left out."""
    names = lambda roots: {p.relative_to(study_keys.PROJECT_ROOT).as_posix() for p in study_keys.source_files(roots)}  # noqa: E731
    nmpc, adaptive = names(("baselines.mpc",)), names(("baselines.adaptive_mpc",))
    assert {"baselines/mpc.py", "baselines/transcription.py", "baselines/lgl.py", "towcable_env/kernel.py",
            "agents/episodes.py"} <= nmpc
    assert "baselines/adaptive_mpc.py" not in nmpc and "baselines/estimation.py" not in nmpc
    assert {"baselines/adaptive_mpc.py", "baselines/estimation.py", "baselines/mpc.py"} - adaptive == {"baselines/mpc.py"}
    assert study_keys.source_sha256(("baselines.mpc",)) != study_keys.source_sha256(("baselines.adaptive_mpc",))
    # Closed: every project module any listed file imports is listed.
    for path in study_keys.source_files(("baselines.adaptive_mpc",)):
        if path.suffix == ".py":
            assert {study_keys.module_file(name) for name in study_keys.imported_modules(path)} <= set(
                study_keys.source_files(("baselines.adaptive_mpc",)))


def test_an_agents_loading_is_in_its_own_key_not_a_baselines():
    """A new learner to load (agents/loading.py) changes the keys of the agents' rows, never a baseline's."""
    from agents.loading import load_agent
    from baselines.mpc import NMPCPolicy

    names = lambda policy: {p.relative_to(study_keys.PROJECT_ROOT).as_posix()  # noqa: E731
                            for p in study_keys.source_files(study_keys.policy_source_modules(policy))}
    agent, baseline = load_agent(TRAINED / "ppo.zip"), NMPCPolicy()
    assert {"agents/loading.py", "agents/residual.py", "agents/episodes.py"} <= names(agent)
    assert "agents/loading.py" not in names(baseline) and "agents/episodes.py" in names(baseline)
    assert robustness.job_key("NMPC", baseline, "none", "off", [3000])["sources_sha256"] == study_keys.source_sha256(
        ("baselines.mpc",))


def test_code_bytes_ignore_docstrings_and_comments(tmp_path):
    """A kept row survives a docstring or a comment edited, not a changed line of code."""
    path = tmp_path / "module.py"
    path.write_text('"""Module doc."""\ndef f(x):\n    """Doc."""\n    return x + 1  # why\n')
    before = study_keys.code_bytes(path)
    path.write_text('"""Another doc."""\ndef f(x):\n    """Other."""\n    # a comment\n    return x + 1\n')
    assert study_keys.code_bytes(path) == before
    path.write_text('"""Module doc."""\ndef f(x):\n    """Doc."""\n    return x + 2\n')
    assert study_keys.code_bytes(path) != before


def test_every_committed_cell_is_named_by_its_keys_digest():
    """The study's kept cells (docs/results/robustness_cells) are found again only if the digest of the key beside
    each is its name: a change to the key's canonical JSON would make every one of them stale."""
    cells = sorted(path for path in (study_keys.PROJECT_ROOT / "docs" / "results" / "robustness_cells").glob("*.json")
                   if not path.name.startswith("."))  # not a running study's temporary file
    assert len(cells) > 100
    for path in cells:
        text = path.read_text()
        key = json.loads(text)
        assert path.stem.rsplit("__", 1)[1] == study_keys.key_digest(key), path.name
        assert text == study_keys.key_json(key) + "\n", path.name
