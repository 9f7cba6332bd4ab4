"""The built wheel (not only the checkout) carries models/ and assets/."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                    "--no-build-isolation", "-q", "-w", str(out)], check=True)
    (path,) = out.glob("dart_drake-*.whl")
    return path


def test_wheel_lists_models_and_assets(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for needed in ("dart_drake/models/package.xml", "dart_drake/models/xarm7/xarm7.urdf",
                   "dart_drake/models/tray/tray.sdf",
                   "dart_drake/assets/scenarios/default.yaml",
                   "dart_drake/assets/scenarios/paper.yaml",
                   "dart_drake/assets/paper/table_ii.csv"):
        assert needed in names, needed


def test_installed_wheel_resolves_package_urls(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q",
                    "--target", str(target), str(wheel)], check=True)
    script = (
        "import dart_drake, sys\n"
        f"assert dart_drake.__file__.startswith({str(target)!r}), dart_drake.__file__\n"
        "from pydrake.multibody.parsing import Parser\n"
        "from pydrake.multibody.plant import MultibodyPlant\n"
        "from dart_drake.parser import ConfigureParser, XARM7_URL, TRAY_URL\n"
        "from dart_drake.scenario import LoadScenario\n"
        "p = MultibodyPlant(0.0); parser = Parser(p); ConfigureParser(parser)\n"
        "parser.AddModels(url=XARM7_URL); parser.SetAutoRenaming(True)\n"
        "parser.AddModels(url=TRAY_URL)\n"
        "LoadScenario('paper'); LoadScenario('default')\n"
        "print('ok')\n")
    env = dict(os.environ, PYTHONPATH=str(target))
    # Run from an empty directory so the checkout is not importable.
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("ok")
