"""Generated Python compiled to machine code with numba, cached on disk.

`ShootingRollout` generates the model's step and Jacobian as Python statements
(`NumpyFunction`); with ``backend="numba"`` those statements become loops that numba
compiles, so the MPC's rollout and its per-stage Jacobians cost microseconds instead of
milliseconds of interpreter and numpy-call overhead. A generated module is written once to
the cache directory under the hash of its source, so numba's own cache (``cache=True``)
finds the machine code on the next run: the first construction of a model compiles (seconds),
later ones in any process load it.
"""

import hashlib
import importlib.util
import math
import os
import re
import sys
import tempfile
from pathlib import Path

#: `NumpyFunction`'s ``np`` names, spelled for numba's nopython mode.
_NUMBA_NAMES = {
    "sin": "math.sin", "cos": "math.cos", "tan": "math.tan", "arcsin": "math.asin",
    "arccos": "math.acos", "arctan": "math.atan", "arctan2": "math.atan2",
    "sinh": "math.sinh", "cosh": "math.cosh", "tanh": "math.tanh", "exp": "math.exp",
    "log": "math.log", "sqrt": "math.sqrt", "power": "math.pow", "ceil": "math.ceil",
    "floor": "math.floor", "abs": "abs", "minimum": "min", "maximum": "max",
}
_NP_NAME = re.compile(r"\bnp\.(\w+)")

#: The header of every generated module: numba's ``error_model="numpy"`` gives inf and nan
#: where Python would raise (a division by zero in a diverging rollout).
HEADER = (
    "import math\n\nimport numba\n\ninf = math.inf\nnan = math.nan\n"
    "jit = numba.njit(cache=True, error_model='numpy')\n\n"
)


def available() -> bool:
    """Whether numba can be imported."""
    return importlib.util.find_spec("numba") is not None


def scalar_statement(line: str) -> str:
    """A generated statement with its ``np.`` functions replaced by numba's scalar ones.

    Raises:
        KeyError: naming a function without a scalar counterpart here.
    """
    def name(match):
        if match.group(1) not in _NUMBA_NAMES:
            raise KeyError(f"no numba scalar function for np.{match.group(1)}")
        return _NUMBA_NAMES[match.group(1)]

    return _NP_NAME.sub(name, line)


def cache_directory() -> Path:
    """Where generated modules live: ``$DART_DRAKE_CACHE``, else
    ``$XDG_CACHE_HOME/dart_drake/jit`` (``~/.cache`` by default), else a temporary one."""
    if os.environ.get("DART_DRAKE_CACHE"):
        return Path(os.environ["DART_DRAKE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "dart_drake" / "jit"


def load_module(source: str):
    """Imports the generated module ``source`` (written to `cache_directory` under the hash
    of its text, atomically; an unwritable cache falls back to a temporary directory)."""
    digest = hashlib.sha256(source.encode()).hexdigest()[:24]
    name = f"dart_drake_jit_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    for directory in (cache_directory(), Path(tempfile.gettempdir()) / "dart_drake_jit"):
        try:
            directory.mkdir(parents=True, exist_ok=True)
            path = directory / f"{name}.py"
            if not path.exists() or path.read_text() != source:
                # New here: numba compiles it at its first call (seconds, once).
                print(f"dart_drake: compiling generated code with numba, once per model on "
                      f"this machine (~10 s), cached in {directory}", file=sys.stderr)
                fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
                with os.fdopen(fd, "w") as f:
                    f.write(source)
                os.replace(tmp, path)
            break
        except OSError:
            continue
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[name] = module
    return module


__all__ = ["HEADER", "available", "cache_directory", "load_module", "scalar_statement",
           "math"]
