"""The package's top-level API: one import for the everyday names, and a version."""

import subprocess
import sys

import pytest


def test_the_everyday_names_import_from_the_package():
    from dart_drake import LoadScenario, MakeClosedLoop, run_episode
    from dart_drake.closed_loop import MakeClosedLoop as closed_loop_factory
    from dart_drake.episode import run_episode as episode_run
    from dart_drake.scenario import LoadScenario as scenario_loader
    assert (LoadScenario, MakeClosedLoop, run_episode) == (
        scenario_loader, closed_loop_factory, episode_run)
    import dart_drake
    for name in dart_drake.__all__:
        assert getattr(dart_drake, name) is not None, name
        assert name in dir(dart_drake)
    with pytest.raises(AttributeError, match="no attribute 'MakeClosedLop'"):
        dart_drake.MakeClosedLop  # noqa: B018


def test_version_is_the_installed_distributions():
    from importlib.metadata import version

    import dart_drake
    assert dart_drake.__version__ == version("dart_drake")
    assert dart_drake.__version__[0].isdigit()


def test_importing_the_package_loads_no_heavy_module():
    # The names load on first use: `import dart_drake` (and the CLI's --help) stay quick.
    code = ("import sys, dart_drake; print(dart_drake.__version__); "
            "print(sorted(m for m in ('torch', 'pydrake', 'dart_drake.closed_loop') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out[1] == "[]"
