"""The newcomer's examples run for real (headless, short episodes) and print values a
reader can use: units, a few digits, success (not just "not dropped")."""

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name, *args, timeout=300):
    result = subprocess.run([sys.executable, str(EXAMPLES / name), *args],
                            capture_output=True, text=True, timeout=timeout,
                            stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


def test_run_with_meshcat():
    # No browser needed: Meshcat serves to nobody; the script does not wait for Enter
    # without a terminal.
    out = run_example("run_with_meshcat.py", "--station", "gimbal", "--object", "sphere",
                      "--duration", "0.3")
    assert re.search(r"^Meshcat: http://\S+$", out, re.M)
    assert re.search(r"status: ok$", out, re.M)
    assert re.search(r"success: (True|False)$", out, re.M)
    error = re.search(r"final_error_m: ([0-9.e-]+) m \(([0-9.]+) mm\)", out)
    # 0.3 s in, the 2.5 cm sphere has not yet rolled far from the centre: ~0.1 m to go.
    assert error and 0.02 < float(error.group(1)) < 0.12
    assert re.search(r"mpc_solve_ms_median: [0-9.]+ ms$", out, re.M)
    assert not re.search(r"\d\.\d{8,}", out), out  # no 16-digit floats


def test_three_shapes(tmp_path):
    figure = tmp_path / "three_shapes.png"
    out = run_example("three_shapes.py", "--duration", "2", "--out", str(figure))
    rows = dict(re.findall(r"^\s*(cube|cylinder|sphere): (.*)$", out, re.M))
    assert set(rows) == {"cube", "cylinder", "sphere"}, out
    for shape in ("cube", "cylinder"):  # 2 s suffice for these two on the gimbal
        match = re.fullmatch(r"success \(ok\), final error ([0-9.]+) mm, steady-state "
                             r"error ([0-9.]+) mm, settling ([0-9.]+) s", rows[shape])
        assert match, rows[shape]
        assert float(match.group(1)) < 5.0 and float(match.group(3)) < 2.0
    assert rows["sphere"].startswith(("success (ok)", "no success (ok)"))
    assert figure.stat().st_size > 10_000
    assert f"wrote {figure}" in out
