"""The newcomer's examples run for real (headless, short episodes)."""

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
    assert "status: ok" in out
    for key in ("steady_state_error_m", "mpc_solve_ms_median", "realtime_factor"):
        assert key in out


def test_three_shapes(tmp_path):
    figure = tmp_path / "three_shapes.png"
    out = run_example("three_shapes.py", "--duration", "0.3", "--out", str(figure))
    for shape in ("cube", "cylinder", "sphere"):
        assert f"{shape}: settling" in out
    assert out.count("(ok)") == 3
    assert figure.stat().st_size > 10_000
    assert f"wrote {figure}" in out
