"""What a trained policy was made from: the recipe `dart-drake train` records.

`training_recipe` gathers the command line, the PPO settings, the step budget and seed, the
workers and where they ran (``backend``, ``ray_address``), the reward weights, the adapter
settings, the env config, the scenario, the git commit of the code, the library versions
and the machine (its CPU, numpy's BLAS kernel and SIMD targets: the rollouts, like every
closed loop here, change with them). `train` stores it in the policy file's metadata
(``provenance``, read back as `PolicyHandle.provenance`) and in ``train.json`` beside it,
so a policy says how to make it again.
"""

import ctypes
import dataclasses as dc
import importlib.metadata
import platform
import subprocess
from pathlib import Path

#: The distributions whose versions a recipe records (the simulator, the learner, numpy;
#: with ``--backend ray``, ray too).
LIBRARIES = ("drake", "torch", "stable-baselines3", "gymnasium", "numpy")
UNKNOWN = "unknown"


def library_versions(names=LIBRARIES) -> dict:
    """{"python": ..., and each of `names`: its installed version or "unknown"}."""
    versions = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = UNKNOWN
    return versions


def openblas_core() -> str | None:
    """The kernel numpy's bundled OpenBLAS runs (e.g. "Haswell"; ``OPENBLAS_CORETYPE``
    chooses another), or None if unknown (another BLAS, or no such symbol)."""
    import numpy as np
    libs = Path(np.__file__).resolve().parent.parent / "numpy.libs"
    for lib in sorted(libs.glob("*openblas*")):
        try:
            handle = ctypes.CDLL(str(lib))
        except OSError:
            continue
        for name in ("scipy_openblas_get_corename64_", "openblas_get_corename64_",
                     "openblas_get_corename"):
            function = getattr(handle, name, None)
            if function is not None:
                function.restype = ctypes.c_char_p
                return function().decode()
    return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or UNKNOWN


def numpy_simd() -> str:
    """The SIMD targets numpy dispatches to on this CPU beyond its build's baseline (e.g.
    "X86_V3", or "X86_V3 X86_V4" with AVX-512; "none" with none found,
    ``NPY_DISABLE_CPU_FEATURES`` removes some). numpy's tanh, exp, sin, ... differ in the
    last bits between these paths, so trajectories do too, whatever the BLAS kernel."""
    import numpy as np
    try:
        found = np.show_config(mode="dicts")["SIMD Extensions"].get("found") or []
    except (KeyError, TypeError, AttributeError):  # Another numpy's layout.
        return UNKNOWN
    return " ".join(found) if found else "none"


def machine() -> dict:
    """{"cpu": the CPU model, "openblas_core": numpy's BLAS kernel (or "unknown"),
    "numpy_simd": numpy's SIMD targets (`numpy_simd`), "platform": the OS and
    architecture}: what a rerun on another machine can differ in."""
    return {"cpu": _cpu_model(), "openblas_core": openblas_core() or UNKNOWN,
            "numpy_simd": numpy_simd(), "platform": platform.platform()}


def _git(folder: Path, *args) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(folder), *args], capture_output=True,
                              text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):  # No git, or it hung.
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_state(package_dir: Path | None = None) -> dict:
    """{"git_commit": the commit of the checkout the package runs from, or "unknown",
    "git_dirty": whether tracked files differ from it (None when unknown)}.

    Only a checkout that tracks this package counts: an installed wheel has no commit,
    even when its environment lies inside some other work tree.
    """
    package_dir = Path(package_dir or Path(__file__).resolve().parents[1]).resolve()
    top = _git(package_dir, "rev-parse", "--show-toplevel")
    commit = _git(package_dir, "rev-parse", "HEAD")
    tracked = False
    if top and commit:
        try:
            init = (package_dir / "__init__.py").relative_to(Path(top).resolve())
        except ValueError:
            init = None
        tracked = init is not None and _git(Path(top), "ls-files", "--error-unmatch",
                                            str(init)) is not None
    if not tracked:
        return {"git_commit": UNKNOWN, "git_dirty": None}
    status = _git(Path(top), "status", "--porcelain", "--untracked-files=no")
    return {"git_commit": commit, "git_dirty": None if status is None else bool(status)}


def training_recipe(config, *, scenario, scenario_source: str, adapter_config, env_config,
                    command=None, resumed_from=None, timesteps_done=None) -> dict:
    """The recipe of a training run, JSON-able.

    Args:
        config: The run's `TrainConfig`.
        scenario: The scenario the envs are built from (recorded in full, as YAML).
        scenario_source: What ``--scenario`` named (a preset or a file).
        adapter_config: The `PpoAdapterConfig` the policy is trained for.
        env_config: The `TrainingEnvConfig` of the workers (its reward goes to
            ``reward_weights``).
        command: The command line (a list of words) when run from it, else None.
        resumed_from: The checkpoint the run continued from, if any.
        timesteps_done: The environment steps taken (None until training has ended).
    """
    from dart_drake.scenario import DumpScenario
    env = dc.asdict(env_config)
    reward = env.pop("reward")
    adapter = dc.asdict(adapter_config)
    # Not settings of the policy: which policy file a loop loads, and the training mode.
    for name in ("policy", "use_external_action"):
        adapter.pop(name, None)
    if isinstance(scenario_source, Path):
        scenario_source = str(scenario_source)
    return {
        "command": None if command is None else [str(word) for word in command],
        "timesteps": int(config.timesteps),
        "timesteps_done": None if timesteps_done is None else int(timesteps_done),
        "max_wall_minutes": float(config.max_wall_minutes),
        "seed": int(config.seed),
        "workers": int(config.workers),
        # Where the workers ran: it does not change the rollouts, but says how to rerun.
        "backend": config.backend,
        "ray_address": config.ray_address,
        "train_config": dc.asdict(config),
        "reward_weights": reward,
        "adapter": adapter,
        "env": env,
        "scenario": scenario_source,
        "scenario_yaml": DumpScenario(scenario),
        "resumed_from": None if resumed_from is None else str(resumed_from),
        **git_state(),
        "versions": library_versions(
            LIBRARIES + (("ray",) if config.backend == "ray" else ())),
        # Where the driver ran (workers elsewhere, with --backend ray, may differ).
        "machine": machine(),
    }
