"""The command line: bad input is one line naming the bad value and exit status 2."""

import subprocess
import sys

import pytest

from dart_drake.cli import main


@pytest.mark.parametrize("argv, needle", [
    (["run", "--mass", "0"], "object.mass"),
    (["run", "--mass", "-1"], "object.mass"),
    (["run", "--friction", "-0.2"], "object.friction"),
    (["run", "--goal", "0.5", "0.0"], "goal"),
    (["run", "--goal", "nan", "0.0"], "goal"),
    (["run", "--scenario", "/nonexistent/scenario.yaml"], "not found"),
    (["run", "--method", "lmpc", "--policy", "/nonexistent/policy.pt"], "policy"),
    (["run", "--duration", "-3"], "duration"),
])
def test_bad_input_exits_2_with_one_line(argv, needle, capsys, tmp_path):
    argv = argv + ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_broken_yaml_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("object: {shape: cube\nmass: [")
    assert main(["run", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err


def test_unknown_yaml_key(tmp_path, capsys):
    bad = tmp_path / "typo.yaml"
    bad.write_text("objekt: {shape: cube}\n")
    assert main(["run", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "objekt" in capsys.readouterr().err


def test_unwritable_results_directory(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["run", "--duration", "0.1", "--out", str(blocker / "sub")]) == 2
    assert "not writable" in capsys.readouterr().err


def test_unknown_object_is_rejected_by_the_parser():
    result = subprocess.run([sys.executable, "-m", "dart_drake.cli", "run", "--object",
                             "pyramid"], capture_output=True, text=True)
    assert result.returncode == 2
    assert "pyramid" in result.stderr
