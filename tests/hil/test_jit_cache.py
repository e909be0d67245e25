"""numba's cache folder: never beside the sources, one folder per version of the compiled sources."""
from __future__ import annotations

from pathlib import Path

from hil import jit_cache

REPO = Path(__file__).resolve().parents[2]


def test_every_module_with_compiled_functions_is_in_the_digest():
    compiled = {str(path.relative_to(REPO)) for folder in ("plant", "controller", "hil")
                for path in (REPO / folder).rglob("*.py")
                if "@njit" in path.read_text() or "jit_equations import njit" in path.read_text()}
    assert compiled and compiled <= set(jit_cache.COMPILED_SOURCES)


def test_the_folder_moves_when_a_callee_module_changes(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    before = jit_cache.default_cache_dir()
    assert Path(before).parent == tmp_path / "brake-hil" / "numba"
    original = Path.read_bytes

    def edited(path):
        data = original(path)
        return data + b"\n# edited" if path.name == "jit_equations.py" else data

    monkeypatch.setattr(Path, "read_bytes", edited)
    assert jit_cache.default_cache_dir() != before


def test_a_user_setting_is_kept(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    jit_cache.use_default_cache_dir()
    import os
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    jit_cache.use_default_cache_dir()
    assert os.environ["NUMBA_CACHE_DIR"] == jit_cache.default_cache_dir()
    assert not os.environ["NUMBA_CACHE_DIR"].startswith(str(REPO))
