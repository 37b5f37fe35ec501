"""The on-disk cache of the compiled kernels."""
from towcable_env import jit


def test_kernel_cache_directory_is_keyed_by_the_package_sources(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    first = jit._cache_directory()
    assert first.parent == tmp_path / "towcable" and first == jit._cache_directory()
    monkeypatch.setattr(jit.Path, "read_bytes", lambda self: b"edited " + self.name.encode())
    assert jit._cache_directory() != first
