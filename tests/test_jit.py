"""The on-disk cache of the compiled kernels (``towcable_env/jit.py``)."""
import warnings

import pytest

from towcable import cli
from towcable_env import jit


def test_kernel_cache_is_keyed_by_the_kernel_sources_only(tmp_path, monkeypatch):
    monkeypatch.setenv("TOWCABLE_CACHE_DIR", str(tmp_path))
    first = jit._cache_directory()
    assert first.parent == tmp_path and first.name.startswith("numba-") and first == jit._cache_directory()
    original = jit.Path.read_bytes

    def edited(name):
        return lambda self: (b"edited " if self.name == name else b"") + original(self)

    monkeypatch.setattr(jit.Path, "read_bytes", edited("rendering.py"))
    assert jit._cache_directory() == first  # the renderer is not compiled
    monkeypatch.setattr(jit.Path, "read_bytes", edited("model.py"))
    assert jit._cache_directory() != first  # the equations are


def test_cache_directory_follows_xdg_without_towcable_cache_dir(tmp_path, monkeypatch):
    monkeypatch.delenv("TOWCABLE_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert jit._cache_directory().parent == tmp_path / "towcable"


def test_an_unwritable_cache_compiles_in_memory_with_one_warning(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setattr(jit, "CACHE_DIRECTORY", blocker / "numba-x")
    with pytest.warns(RuntimeWarning, match="cannot be written.*TOWCABLE_CACHE_DIR"):
        double = jit.cached_njit()(lambda x: 2 * x)
    assert double(21) == 42
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second kernel: no second warning
        triple = jit.cached_njit()(lambda x: 3 * x)
    assert triple(2) == 6


def test_warmup_command_reports_where_the_kernels_went(capsys):
    assert cli.main(["warmup"]) == 0
    assert "kernels ready in" in capsys.readouterr().out
