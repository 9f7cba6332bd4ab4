"""The tree passes the linter with the project's configuration (pyproject.toml [tool.ruff])."""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    # ruff comes with the test extra: without it this check would pass unseen, so it fails.
    assert importlib.util.find_spec("ruff") is not None, (
        "ruff is not installed: pip install -e '.[test]' (the test extra pins it)")
    result = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", "."],
        cwd=ROOT, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
