"""`dart_drake.rl.provenance`: the machine a recipe records names numpy's BLAS kernel."""

import os
import subprocess
import sys

import pytest

from dart_drake.rl.provenance import machine, openblas_core

_PRINT_CORE = "from dart_drake.rl.provenance import openblas_core; print(openblas_core())"


def _core_with(coretype: str | None) -> str:
    """The kernel a child process reports, with OPENBLAS_CORETYPE set to `coretype` (None:
    this process's environment as it is)."""
    env = dict(os.environ)
    if coretype is not None:
        env["OPENBLAS_CORETYPE"] = coretype
    done = subprocess.run([sys.executable, "-c", _PRINT_CORE], env=env, capture_output=True,
                          text=True, timeout=120, check=True)
    return done.stdout.strip()


def test_the_recorded_kernel_is_the_one_numpy_runs():
    """OPENBLAS_CORETYPE chooses the kernel (in a child process: never in this one); the
    function reads the kernel that runs, so a child with this process's environment reports
    this process's kernel."""
    if openblas_core() is None:
        pytest.skip("numpy's BLAS is not a bundled OpenBLAS here")
    assert _core_with("Sandybridge") == "Sandybridge"
    assert _core_with(None) == openblas_core() == machine()["openblas_core"]


def test_the_machine_names_cpu_kernel_and_platform():
    record = machine()
    assert set(record) == {"cpu", "openblas_core", "platform"}
    assert all(isinstance(v, str) and v for v in record.values())
