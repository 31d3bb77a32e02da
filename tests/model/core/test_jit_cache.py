"""The compiled code's cache folder is keyed on every source of the compiled core."""

import numba

from model.core import jit_cache


def test_the_key_changes_with_any_compiled_source(tmp_path, monkeypatch):
    for sub, name in (("core", "dynamics.py"), ("sim", "integrate.py")):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / name).write_text("x = 1\n")
    monkeypatch.setattr(jit_cache, "_HERE", tmp_path)
    key = jit_cache.source_key()
    assert jit_cache.source_key() == key
    # a change in the equations' file, which the integrator's file does not see
    (tmp_path / "core" / "dynamics.py").write_text("x = 2\n")
    assert jit_cache.source_key() != key


def test_a_user_cache_folder_is_left_alone(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    before = numba.config.CACHE_DIR
    assert jit_cache.configure() is None
    assert numba.config.CACHE_DIR == before


def test_the_folder_is_under_the_user_cache(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    before = numba.config.CACHE_DIR
    try:
        path = jit_cache.configure()
        assert path == str(tmp_path / "ipwec" / "numba" / jit_cache.source_key())
        assert numba.config.CACHE_DIR == path
    finally:
        numba.config.CACHE_DIR = before
