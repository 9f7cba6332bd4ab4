"""`dart_drake.rl.provenance`: the machine a recipe records names numpy's BLAS kernel."""

import os
import subprocess
import sys

import pytest

from dart_drake.rl.provenance import machine, numpy_simd, openblas_core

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


def test_the_machine_names_cpu_kernel_simd_and_platform():
    record = machine()
    assert set(record) == {"cpu", "openblas_core", "numpy_simd", "platform"}
    assert all(isinstance(v, str) and v for v in record.values())
    assert record["numpy_simd"] == numpy_simd()


def test_the_recorded_simd_targets_are_those_numpy_dispatches_to():
    """numpy's own record of what it found on this CPU; NPY_DISABLE_CPU_FEATURES (in a child
    process) takes targets away, and the record says so."""
    import numpy as np
    found = np.show_config(mode="dicts")["SIMD Extensions"].get("found") or []
    assert numpy_simd() == (" ".join(found) if found else "none")
    if not found:
        pytest.skip("numpy found no SIMD target beyond its baseline on this CPU")
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(found))
    done = subprocess.run([sys.executable, "-c", "from dart_drake.rl.provenance import "
                           "numpy_simd; print(numpy_simd())"], env=env, capture_output=True,
                          text=True, timeout=120, check=True)
    assert done.stdout.strip() == "none"
