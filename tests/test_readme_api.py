"""README's "Python API" snippet runs as printed, and what it prints is right."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _section_code(heading: str, language: str) -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(rf"```{language}\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, f"expected one {language} block under '{heading}'"
    return blocks[0]


def _floats(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", text)]


def test_the_api_snippet_runs_and_its_two_simulations_agree(tmp_path):
    code = _section_code("Python API", "python")
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0].startswith("p_TO after 2 s [m]:") and lines[1].startswith("final p_TO")
    p_simulator = _floats(lines[0].split(":", 1)[1])
    *p_log, final_error = _floats(lines[1].split(":", 1)[1].replace("final error [m]:", ""))
    # The Simulator's state and the episode log's last sample are the same episode.
    assert len(p_simulator) == len(p_log) == 2
    assert max(abs(a - b) for a, b in zip(p_simulator, p_log)) < 1e-4
    # 2 s bring the cube to within a few mm of (0.08, 0.05) on the gimbal.
    assert final_error < 0.005
    assert abs(p_log[0] - 0.08) < 0.005 and abs(p_log[1] - 0.05) < 0.005
    assert (tmp_path / "episode.npz").stat().st_size > 10_000
