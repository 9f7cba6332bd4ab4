"""DART on Drake: learning-enhanced MPC for dual-arm non-prehensile tray manipulation.

The API in one import::

    from dart_drake import LoadScenario, MakeClosedLoop, run_episode

`LoadScenario` reads a scenario (a preset name or a YAML file, plus ``scenario_text``
overlays), `MakeTrayStation` builds a station Diagram, `MakeClosedLoop` the closed loop
around it, `run_episode` simulates one episode into an `EpisodeLog`, and
`episode_summary` turns the log into metrics. The names load on first use, so ``import
dart_drake`` (and the command line's ``--help``) stays quick.
"""

import importlib
from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("dart_drake")
except _metadata.PackageNotFoundError:  # A source tree that was never installed.
    __version__ = "0+unknown"

# Public name -> the module that defines it.
_EXPORTS = {
    "ConfigError": "dart_drake.scenario",
    "Scenario": "dart_drake.scenario",
    "LoadScenario": "dart_drake.scenario",
    "DumpScenario": "dart_drake.scenario",
    "ApplyScenarioText": "dart_drake.scenario",
    "ListPresets": "dart_drake.scenario",
    "MakeTrayStation": "dart_drake.station",
    "MakeClosedLoop": "dart_drake.closed_loop",
    "run_episode": "dart_drake.episode",
    "EpisodeLog": "dart_drake.episode",
    "episode_summary": "dart_drake.episode",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'dart_drake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # Later look-ups skip this hook.
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
