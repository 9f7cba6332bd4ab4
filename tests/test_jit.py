"""The numba module loader: generated source is written once under its hash and compiled
code is cached beside it."""

import sys

import numpy as np
import pytest

from dart_drake.systems import jit

SOURCE = jit.HEADER + "@jit\ndef twice_sin(x, out):\n    for i in range(x.size):\n" \
    "        out[i] = 2.0 * math.sin(x[i])\n"


def test_a_module_is_written_under_its_hash_and_loaded_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DART_DRAKE_CACHE", str(tmp_path / "cache"))
    source = SOURCE + "# test_a_module_is_written_under_its_hash\n"
    module = jit.load_module(source)
    assert "compiling generated code with numba" in capsys.readouterr().err  # (first time)
    files = list((tmp_path / "cache").glob("dart_drake_jit_*.py"))
    assert len(files) == 1 and files[0].read_text() == source
    x, out = np.array([0.0, 0.5, -1.0]), np.empty(3)
    module.twice_sin(x, out)
    np.testing.assert_array_equal(out, 2.0 * np.array([0.0, np.sin(0.5), np.sin(-1.0)]))
    assert jit.load_module(source) is module
    assert sys.modules[files[0].stem] is module
    del sys.modules[files[0].stem]
    jit.load_module(source)  # from the file already written: no note
    assert capsys.readouterr().err == ""


def test_an_unwritable_cache_falls_back_to_a_temporary_directory(tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("DART_DRAKE_CACHE", str(blocker / "cache"))  # mkdir fails
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", None)
    module = jit.load_module(SOURCE + "# test_an_unwritable_cache\n")
    assert list((tmp_path / "tmp" / "dart_drake_jit").glob("dart_drake_jit_*.py"))
    out = np.empty(1)
    module.twice_sin(np.array([1.0]), out)
    assert out[0] == 2.0 * np.sin(1.0)


def test_the_cache_directory_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("DART_DRAKE_CACHE", str(tmp_path))
    assert jit.cache_directory() == tmp_path
    monkeypatch.delenv("DART_DRAKE_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit.cache_directory() == tmp_path / "xdg" / "dart_drake" / "jit"


def test_scalar_statements_use_math():
    assert jit.scalar_statement("t3 = np.tanh(t1) * np.power(t2, 3.0)") == \
        "t3 = math.tanh(t1) * math.pow(t2, 3.0)"
    assert jit.scalar_statement("t4 = np.minimum(np.abs(t1), t2)") == "t4 = min(abs(t1), t2)"
    with pytest.raises(KeyError, match="np.fft"):
        jit.scalar_statement("t5 = np.fft(t1)")
