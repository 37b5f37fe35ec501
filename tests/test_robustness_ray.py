"""The robustness study on Ray (``--ray``): the same rows and kept files as local processes, and a failed job
reported as the local path reports it.

Ray pins its own Gymnasium, so this file runs in the RLlib environment (``.ci/run``, beside
``tests/test_rllib.py``); where Ray is not installed it is skipped.
"""
import pytest

ray = pytest.importorskip("ray")

from agents import robustness  # noqa: E402
from agents.robustness import EPISODE_COLUMNS, robustness_study  # noqa: E402
from towcable_env.files import csv_text  # noqa: E402

#: Two cheap policies (the open loop and LQR), two cells (calm air: no turbulence kernels to compile), three
#: episodes: four jobs.
STUDY = dict(levels=("none",), physics=("off", "on"), episodes=3, include_shipped=False, include_nmpc=False,
             progress=False)


def _kept(directory):
    """The kept files by name, their bytes."""
    return {path.name: path.read_bytes() for path in sorted((directory / "cells").iterdir())}


def test_ray_flies_the_rows_and_keeps_the_files_of_local_processes(tmp_path):
    # In this process first: the kernels compiled (into the cache) once, not by every worker at once.
    here = robustness_study(**STUDY, processes=1, output_dir=tmp_path / "here")
    local = robustness_study(**STUDY, processes=2, output_dir=tmp_path / "local")
    assert not ray.is_initialized()
    on_ray = robustness_study(**STUDY, ray_address="local", output_dir=tmp_path / "ray")
    assert not ray.is_initialized()  # the Ray the study started is shut down
    assert len(on_ray) == 2 * 2 * 3 and {r["policy"] for r in on_ray} == {"open loop", "LQR"}
    text = csv_text(on_ray, EPISODE_COLUMNS)
    assert text == csv_text(local, EPISODE_COLUMNS) == csv_text(here, EPISODE_COLUMNS)  # every field, NaN too
    assert _kept(tmp_path / "ray") == _kept(tmp_path / "local") == _kept(tmp_path / "here")  # names (keys), bytes


def test_a_job_that_fails_on_ray_is_named_as_the_local_path_names_it(tmp_path, monkeypatch):
    """A row only the driver's registry holds: Ray's workers cannot build it, so every job fails with the
    worker's own ValueError (unwrapped from Ray's), named with its job, and none is kept."""
    import functools

    monkeypatch.setitem(robustness.OPTIONAL_ROWS, "driver-only", functools.partial(
        robustness.policy_row, "LQR (5 m margin)", "baselines.scenario_policies:ScenarioPolicy", kind="lqr",
        safety_margin=5.0))
    ray.init(num_cpus=2, include_dashboard=False)  # an initialized Ray is used as it is
    try:
        with pytest.raises(RuntimeError, match=r"3 of 3 jobs failed(.|\n)*'LQR' on none_physics-on, seeds "
                                               r"3000..3002: ValueError: optional rows must be among") as error:
            robustness_study(**dict(STUDY, physics=("on",)), extra_policies=["driver-only"],
                             ray_address="auto", output_dir=tmp_path)
        assert ray.is_initialized()  # not the study's to shut down
    finally:
        ray.shutdown()
    assert isinstance(error.value.__cause__, ValueError)
    assert not list((tmp_path / "cells").glob("*.csv"))
