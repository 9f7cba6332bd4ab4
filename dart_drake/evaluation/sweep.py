"""The paper-scale evaluation (`dart-drake sweep`): every method on every configuration
(object x mass x friction) and goal, one closed-loop episode each, resumable, on local
worker processes or Ray tasks.

A sweep directory DIR holds:

* ``sweep.yaml``: the `SweepConfig` of the latest invocation (the manifest);
* ``scenario.yaml``: the base scenario every episode is derived from (station and duration
  applied);
* ``runs.jsonl``: one line per invocation (start, end, wall time, episodes run / skipped,
  the command line, and the git commit of the code at the start with whether its tracked
  files were modified, `dart_drake.rl.provenance.git_state`, and whether that changed
  before the end: ``git_changed_during_run``; and the machine, `provenance.machine`: an
  episode, one trajectory, changes with numpy's BLAS kernel). An invocation killed
  outright (SIGKILL, a lost machine) cannot write its line: while it runs it keeps
  ``running.json``, its record so far, and the next invocation appends that with
  ``killed: true``;
* ``episodes/ID.npz``: the episode's `EpisodeLog`; ``episodes/ID.json``: its summary
  (`episode_summary` plus the configuration, goal and timings), written after the npz. An
  episode that raised (building or running it) leaves only ``ID.json`` with ``status:
  "error"``, the error and its traceback; the sweep goes on;
* ``table.md``, ``table.csv``, ``figures/``: the report (`dart_drake.evaluation.report`).

Every file is written atomically (a hidden temporary file, then a rename), so an
interrupted sweep never leaves a half-written result. An episode counts as finished when its
JSON exists and is not an error (and its npz exists): re-running the same command runs exactly
the missing episodes (and retries the errors); "dropped" and "failed" episodes are results
and are kept.

Goals: for configuration (shape, mass, friction) and goal index i, the goal and the episode's
scenario seed come from their own random stream,
``SeedSequence(seed, spawn_key=(SHAPES.index(shape), round(1e6 mass), round(1e6 friction),
i))``: a uniform angle, then a radius uniform in ``radius`` (`dart_drake.grid.sample_goal`),
then the episode seed. Goals are therefore identical across methods, and adding a method, a
configuration or more goals never changes any other episode's goal. The whole circle of the
largest radius must lie in the area the object can occupy on the tray
(`reachable_half_extents`), so the angle stays uniform. With ``goal_angles`` (a worst-case
set, e.g. goals along the tray's short side) goal i lies at the i-th angle instead: the
stream's angle is drawn and set aside, so the radius and the episode seed are those of the
sampled sweep, and each goal at the largest radius must lie in that area.

Episode ids are stable file names, ``{method}-{shape}-m{mass:g}-mu{friction:g}-g{i:02d}``
(e.g. ``pmpc-cube-m1-mu0.05-g07``); episodes run goal-major (every cell's goal 0 first), so
a partial sweep fills the whole table evenly.

pydrake diagrams do not pickle: each episode is built and run inside a worker process
(`multiprocessing` spawn context, or a Ray task) from its scenario YAML text and method. The
worker returns the summary and the npz bytes; the driver writes the files, so a Ray cluster
needs no shared file system.
"""

import dataclasses as dc
import datetime
import difflib
import json
import logging
import math
import multiprocessing
import os
import socket
import sys
import tempfile
import time
import traceback
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

from dart_drake.files import check_writable, read_json, write_atomic, write_json
from dart_drake.grid import (
    EPISODE_SECONDS,
    FRICTIONS,
    GOAL_RADIUS,
    GOALS_PER_CONFIGURATION,
    MASSES,
    grid_object,
    sample_goal,
)
from dart_drake.names import METHODS, SHAPES, STATIONS
from dart_drake.ray_cluster import BACKENDS, check_ray_installed, ray_session
from dart_drake.rl.provenance import git_state, machine
from dart_drake.scenario import ConfigError

# The paper's evaluation: 3 methods x 18 configurations x 20 goals, 20 s each.
FULL_SWEEP_EPISODES = (len(METHODS) * len(SHAPES) * len(MASSES) * len(FRICTIONS)
                       * GOALS_PER_CONFIGURATION)
FULL_SWEEP_SECONDS = EPISODE_SECONDS
# What `--quick` changes (explicit flags still win): a few short gimbal episodes that
# still cover every figure (Fig. 4 needs each shape at 1 kg, mu 0.2).
QUICK = {"station": "gimbal", "duration": 2.0, "goals": 1, "masses": [1.0],
         "frictions": [0.2]}
# Summary keys that measure the machine rather than the episode (they differ run to run).
TIMING_KEYS = frozenset({"wall_time_s", "realtime_factor", "mpc_solve_ms_median",
                         "mpc_solve_ms_p99", "mpc_solve_s_total", "build_time_s",
                         "episode_wall_time_s"})


@dc.dataclass
class SweepConfig:
    """What a sweep runs and where (the fields of ``dart-drake sweep``).

    Attributes:
        methods: subset of "pmpc", "rmpc", "lmpc".
        objects: subset of "cube", "cylinder", "sphere" (the paper's sizes,
            `dart_drake.grid.SHAPE_SIZES`).
        masses: object masses (kg), > 0.
        frictions: object-tray friction coefficients, >= 0.
        goals: goals per configuration.
        radius: [min, max] goal radius (m).
        goal_angles: the goals' directions (deg, from the tray's +x towards +y), goal i at
            the i-th; empty (the default) = uniform angles. ``goals`` is their count.
        seed: the sweep's seed (goals and per-episode scenario seeds).
        duration: simulated seconds per episode.
        station: "dual_arm" | "gimbal".
        workers: parallel episodes (worker processes, or Ray CPUs of a local Ray).
        out: the sweep directory.
        backend: "local" (worker processes) | "ray" (Ray tasks).
        ray_address: an existing Ray cluster to join ("" starts a local Ray).
        quick: the manifest's record that `QUICK` was applied (see `SweepConfig.create`).
        scenario: base scenario file or preset name.
        policy: LMPC policy file instead of the one the scenario names ("" = the
            scenario's ``ppo_adapter.policy``); `base_scenario` sets that field with it.
        max_episodes: run at most this many of the missing episodes, then stop (0 = all):
            a long sweep in pieces.
        log_rate_hz: store each episode's log thinned to this rate
            (`EpisodeLog.thinned`: the signals the report reads, float32, ~13 kB for a 20 s
            episode at 10 Hz instead of ~2 MB) so a sweep directory can be archived (the
            committed ``docs/results/``); 0 keeps the full log at the plant rate. The
            summary's metrics always come from the full log (a 10 Hz log could not show
            the 20 Hz command's ``steady_command_rate_rms``).
    """

    methods: list[str] = dc.field(default_factory=lambda: list(METHODS))
    objects: list[str] = dc.field(default_factory=lambda: list(SHAPES))
    masses: list[float] = dc.field(default_factory=lambda: list(MASSES))
    frictions: list[float] = dc.field(default_factory=lambda: list(FRICTIONS))
    goals: int = GOALS_PER_CONFIGURATION
    radius: list[float] = dc.field(default_factory=lambda: list(GOAL_RADIUS))
    goal_angles: list[float] = dc.field(default_factory=list)
    seed: int = 0
    duration: float = EPISODE_SECONDS
    station: str = "dual_arm"
    workers: int = 1
    out: str = "results/sweep"
    backend: str = "local"
    ray_address: str = ""
    quick: bool = False
    scenario: str = "default"
    policy: str = ""
    max_episodes: int = 0
    log_rate_hz: float = 0.0

    @classmethod
    def create(cls, quick: bool = False, **overrides) -> "SweepConfig":
        """The defaults, then `QUICK` if `quick`, then `overrides` (None values ignored)."""
        values = {k: list(v) if isinstance(v, list) else v for k, v in QUICK.items()
                  } if quick else {}
        values.update({k: v for k, v in overrides.items() if v is not None})
        if values.get("goal_angles") and overrides.get("goals") is None:
            values["goals"] = len(values["goal_angles"])  # one goal per angle
        return cls(quick=quick, **values)

    def validate(self) -> None:
        """Raises ConfigError naming the first bad value."""
        _check_members("--methods", self.methods, METHODS)
        _check_members("--objects", self.objects, SHAPES)
        for name, values, low, strict in (("--masses", self.masses, 0.0, True),
                                          ("--frictions", self.frictions, 0.0, False)):
            if not values:
                raise ConfigError(f"{name} must name at least one value")
            for v in values:
                if not math.isfinite(v) or v < low or (strict and v == low):
                    rel = ">" if strict else ">="
                    raise ConfigError(f"{name}: each value must be finite and {rel} {low:g}, "
                                      f"got {v!r}")
        if self.goals < 1:
            raise ConfigError(f"--goals must be >= 1, got {self.goals!r}")
        for a in self.goal_angles:
            if not math.isfinite(a):
                raise ConfigError(f"--goal-angles: each angle must be finite (deg), got {a!r}")
        if self.goal_angles and self.goals != len(self.goal_angles):
            raise ConfigError(f"--goals {self.goals!r} with {len(self.goal_angles)} "
                              "--goal-angles: one goal per angle (leave --goals out)")
        if (len(self.radius) != 2 or not all(math.isfinite(r) for r in self.radius)
                or not 0 <= self.radius[0] <= self.radius[1]):
            raise ConfigError(f"--radius must be MIN MAX with 0 <= MIN <= MAX, got "
                              f"{list(self.radius)!r}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed!r}")
        if not math.isfinite(self.duration) or self.duration <= 0:
            raise ConfigError(f"--duration must be > 0, got {self.duration!r}")
        if self.station not in STATIONS:
            raise ConfigError(f"--station must be one of {STATIONS}, got {self.station!r}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers!r}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"--backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.max_episodes < 0:
            raise ConfigError(f"--max-episodes must be >= 0, got {self.max_episodes!r}")
        if not math.isfinite(self.log_rate_hz) or self.log_rate_hz < 0:
            raise ConfigError(f"--log-rate must be >= 0 Hz (0 = the full log), got "
                              f"{self.log_rate_hz!r}")
        if self.backend == "ray":
            check_ray_installed()


def _check_members(flag: str, values, allowed) -> None:
    if not values:
        raise ConfigError(f"{flag} must name at least one of {allowed}")
    for v in values:
        if v not in allowed:
            raise ConfigError(f"{flag}: unknown value {v!r} (expected one of {allowed})")


def _unique(values) -> list:
    """`values` without repeats, in order (a repeated flag value is one episode set)."""
    return list(dict.fromkeys(values))


# ------------------------------------------------------------------------------ goals
def _micro(value: float) -> int:
    return round(value * 1e6)


def goal_rng(seed: int, shape: str, mass: float, friction: float,
             index: int) -> np.random.Generator:
    """The random stream of goal `index` of configuration (shape, mass, friction)."""
    key = (SHAPES.index(shape), _micro(mass), _micro(friction), int(index))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


def sample_sweep_goal(seed: int, shape: str, mass: float, friction: float, index: int,
                      radius=GOAL_RADIUS, angle_deg: float | None = None
                      ) -> tuple[list[float], int]:
    """(goal p_TO, episode scenario seed) of goal `index` of a configuration; with
    ``angle_deg`` the goal lies in that direction (the stream's angle set aside, so radius
    and seed are the sampled goal's)."""
    rng = goal_rng(seed, shape, mass, friction, index)
    goal = sample_goal(rng, tuple(radius), angle_deg)
    return goal, int(rng.integers(2**31 - 1))


def episode_id(method: str, shape: str, mass: float, friction: float, index: int) -> str:
    """The stable file name (without suffix) of one episode."""
    return f"{method}-{shape}-m{mass:g}-mu{friction:g}-g{index:02d}"


@dc.dataclass(frozen=True)
class EpisodeTask:
    """One episode, as sent to a worker (plain data: it pickles)."""

    episode_id: str
    method: str
    shape: str
    mass: float
    friction: float
    goal_index: int
    goal: tuple
    seed: int
    scenario_yaml: str
    log_rate_hz: float = 0.0

    def labels(self) -> dict:
        """The fields every summary of this episode carries."""
        return {"episode_id": self.episode_id, "method": self.method, "object": self.shape,
                "mass": self.mass, "friction": self.friction, "goal_index": self.goal_index,
                "goal": list(self.goal), "seed": self.seed}


@dc.dataclass
class EpisodeResult:
    """What a worker returns: the summary and the EpisodeLog npz bytes (None on error)."""

    summary: dict
    npz: bytes | None = None


def base_scenario(config: SweepConfig, data: str | None = None):
    """The scenario every episode derives from: the base file with station and duration,
    and ``policy`` as its ``ppo_adapter.policy`` (so scenario.yaml records the policy).
    ``data``: the base file's text instead of ``config.scenario`` (`check_resumable`)."""
    from dart_drake.scenario import LoadScenario, ScenarioOverlay
    overlays = ([ScenarioOverlay({"ppo_adapter": {"policy": config.policy}})]
                if config.policy else [])
    scenario = LoadScenario(None if data is not None else config.scenario, data=data,
                            scenario_text=overlays)
    scenario.station = config.station  # Both checked by SweepConfig.validate.
    scenario.duration = config.duration
    return scenario


def _check_radius_on_tray(config: SweepConfig, base) -> None:
    from dart_drake.scenario import reachable_half_extents
    for shape in config.objects:
        probe = dc.replace(base, object=grid_object(base.object, shape, base.object.mass,
                                                    base.object.friction))
        hx, hy = reachable_half_extents(probe)
        r = config.radius[1]
        for a in config.goal_angles:
            x, y = r * math.cos(math.radians(a)), r * math.sin(math.radians(a))
            if abs(x) > hx or abs(y) > hy:
                raise ConfigError(
                    f"--goal-angles {a:g} at --radius max {r!r} m puts the {shape} goal at "
                    f"({x:.3f}, {y:.3f}) m, off the tray: the object can reach "
                    f"|x| <= {hx:.3f}, |y| <= {hy:.3f} m")
        if not config.goal_angles and r > min(hx, hy):
            raise ConfigError(
                f"--radius max {config.radius[1]!r} m puts {shape} goals off the tray: the "
                f"object can reach |x| <= {hx:.3f}, |y| <= {hy:.3f} m, so every direction "
                f"needs a radius <= {min(hx, hy):.3f} m")


def plan_episodes(config: SweepConfig, base=None) -> list[EpisodeTask]:
    """Every episode of the sweep, goal-major, with its scenario YAML.

    Raises:
        ConfigError: a bad config value, or goals off the tray.
    """
    import copy

    from dart_drake.scenario import DumpScenario
    config.validate()
    base = base if base is not None else base_scenario(config)
    _check_radius_on_tray(config, base)
    if "lmpc" in config.methods:
        from dart_drake.controllers import policy_file
        policy_file(base)  # A missing policy is bad input, not one error per episode.
    methods, shapes = _unique(config.methods), _unique(config.objects)
    masses, frictions = _unique(config.masses), _unique(config.frictions)
    tasks = []
    for index in range(config.goals):
        for shape in shapes:
            for mass in masses:
                for friction in frictions:
                    goal, seed = sample_sweep_goal(
                        config.seed, shape, mass, friction, index, config.radius,
                        config.goal_angles[index] if config.goal_angles else None)
                    scenario = copy.deepcopy(base)
                    scenario.object = grid_object(scenario.object, shape, mass, friction)
                    scenario.goal = list(goal)
                    scenario.seed = seed  # Valid: the grid and the radius were checked.
                    text = DumpScenario(scenario)
                    for method in methods:
                        tasks.append(EpisodeTask(
                            episode_id=episode_id(method, shape, mass, friction, index),
                            method=method, shape=shape, mass=float(mass),
                            friction=float(friction), goal_index=index, goal=tuple(goal),
                            seed=seed, scenario_yaml=text,
                            log_rate_hz=float(config.log_rate_hz)))
    return tasks


# ------------------------------------------------------------------------------ worker
def _quiet_drake() -> None:
    # Ipopt's iteration-limit warnings from every worker would bury the progress bar; the
    # MPC's failure count is in each summary.
    logging.getLogger("drake").setLevel(logging.ERROR)


def error_result(task: EpisodeTask, error: BaseException, tb: str = "",
                 started: float | None = None) -> EpisodeResult:
    """The result recorded for an episode that raised."""
    summary = task.labels()
    summary.update(status="error", error=f"{type(error).__name__}: {error}",
                   traceback=tb or "".join(traceback.format_exception(error)))
    if started is not None:
        summary["episode_wall_time_s"] = time.perf_counter() - started
    return EpisodeResult(summary=summary, npz=None)


def run_sweep_episode(task: EpisodeTask) -> EpisodeResult:
    """Builds and runs one episode (in a worker process or Ray task); never raises."""
    _quiet_drake()
    started = time.perf_counter()
    try:
        from dart_drake.closed_loop import MakeClosedLoop
        from dart_drake.episode import episode_summary, run_episode
        from dart_drake.scenario import LoadScenario
        scenario = LoadScenario(data=task.scenario_yaml)
        loop = MakeClosedLoop(scenario, task.method)
        build_time = time.perf_counter() - started
        log = run_episode(scenario, task.method, loop=loop)
        summary = episode_summary(log)
        if task.log_rate_hz:
            log = log.thinned(task.log_rate_hz)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "episode.npz"
            log.save(path)
            npz = path.read_bytes()
    except Exception as e:  # noqa: BLE001 - every failure is a recorded result.
        return error_result(task, e, traceback.format_exc(), started)
    summary.update(task.labels())
    summary.update(duration=scenario.duration, build_time_s=build_time,
                   episode_wall_time_s=time.perf_counter() - started,
                   npz=f"{task.episode_id}.npz", log_rate_hz=task.log_rate_hz)
    return EpisodeResult(summary=summary, npz=npz)


# ------------------------------------------------------------------------------ files
def write_result(episodes_dir: Path, result: EpisodeResult) -> None:
    """Writes ``ID.npz`` (if any) and then ``ID.json``, each atomically."""
    name = result.summary["episode_id"]
    if result.npz is not None:
        write_atomic(episodes_dir / f"{name}.npz", result.npz)
    else:
        (episodes_dir / f"{name}.npz").unlink(missing_ok=True)
    write_json(episodes_dir / f"{name}.json", result.summary, "sweep directory", indent=1)


def is_finished(episodes_dir: Path, name: str) -> bool:
    """True when episode `name` has a result that is not an error."""
    summary = read_json(episodes_dir / f"{name}.json")
    if summary is None or summary.get("status") == "error":
        return False
    return (episodes_dir / f"{name}.npz").is_file()


#: The journal of the invocation writing a sweep directory: its `runs.jsonl` record so far
#: (``pid`` and ``host`` added), rewritten after each episode and removed at its end.
RUNNING_FILE = "running.json"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read_journal(out: Path) -> dict | None:
    path = Path(out) / RUNNING_FILE
    if not path.is_file():
        return None
    try:
        return read_json(path)
    except (OSError, ValueError):
        return {}


def check_no_live_sweep(out) -> None:
    """Raises ConfigError if a sweep is writing directory `out`: its journal
    (`RUNNING_FILE`) names a process alive on this host. The command line calls it before
    it writes anything there."""
    record = _read_journal(out) or {}
    pid, host = record.get("pid"), record.get("host")
    if (isinstance(pid, int) and pid != os.getpid() and host == socket.gethostname()
            and _pid_alive(pid)):
        raise ConfigError(f"sweep directory {out}: another sweep (pid {pid}, started "
                          f"{record.get('started')}) is writing it; wait for it or stop it "
                          f"(if no such sweep runs, delete {Path(out) / RUNNING_FILE})")


def check_resumable(config: SweepConfig, scenario_yaml: str | None = None) -> None:
    """Raises ConfigError unless `config` may write its directory: no live sweep there
    (`check_no_live_sweep`), and any sweep already there has the same goals and scenario.
    ``scenario_yaml``: the base scenario's text when it is not yet in a file (the command
    line checks an overlaid scenario before it writes ``base_scenario.yaml``)."""
    from dart_drake.scenario import DumpScenario
    out = Path(config.out)
    check_no_live_sweep(out)
    config.validate()
    _check_resumable(out, config, DumpScenario(base_scenario(config, scenario_yaml)))


def _recover_journal(out: Path) -> None:
    """Appends the record of a killed invocation (its journal, `RUNNING_FILE`) to
    ``runs.jsonl`` with ``killed: true``, its last update as ``finished``.

    Raises:
        ConfigError: if the journal's process is alive (`check_no_live_sweep`).
    """
    record = _read_journal(out)
    if record is None:
        return
    check_no_live_sweep(out)
    record.pop("pid", None)
    record.pop("host", None)
    record.update(killed=True, interrupted=True)
    with open(out / "runs.jsonl", "a") as f:
        f.write(json.dumps(record) + "\n")
    (out / RUNNING_FILE).unlink()


def _prepare_out_dir(out: Path) -> Path:
    episodes = out / "episodes"
    check_writable(episodes, "sweep directory", directory=True)
    return episodes


def _check_resumable(out: Path, config: SweepConfig, scenario_yaml: str) -> None:
    """A directory may only be resumed by a sweep whose goals and scenario are the same."""
    from pydrake.common.yaml import yaml_load_typed
    manifest = out / "sweep.yaml"
    if not manifest.exists():
        return
    try:
        old = yaml_load_typed(schema=SweepConfig, data=manifest.read_text(),
                              defaults=SweepConfig(), allow_schema_with_no_yaml=True)
    except Exception as e:  # Drake raises RuntimeError naming the bad key.
        raise ConfigError(f"cannot read the sweep manifest {manifest}: {e}") from e
    for name, convert in (("seed", int), ("radius", list), ("goal_angles", list)):
        if convert(getattr(old, name)) != convert(getattr(config, name)):
            raise ConfigError(
                f"{out} holds a sweep with {name} {getattr(old, name)!r}, this one has "
                f"{getattr(config, name)!r}: use another --out")
    old_path = out / "scenario.yaml"
    if old_path.exists() and not _same_scenario(old_path.read_text(), scenario_yaml):
        diff = [line for line in difflib.unified_diff(
            old_path.read_text().splitlines(), scenario_yaml.splitlines(), lineterm="", n=0)
            if line[:1] in "+-" and line[:3] not in ("+++", "---")]
        raise ConfigError(
            f"{out} holds a sweep of another scenario ({'; '.join(diff[:2])}): use another "
            f"--out (or the same --scenario, --station and --duration)")


def _same_scenario(old_yaml: str, new_yaml: str) -> bool:
    """Whether two dumped scenarios are the same scenario. A manifest written before a
    setting existed lacks it; read back, it gets that setting's default, which is what its
    episodes ran with (a new setting defaults to the old behaviour), so it still matches."""
    if old_yaml == new_yaml:
        return True
    from dart_drake.scenario import DumpScenario, LayerSets, LoadScenario
    try:
        old = LoadScenario(data=old_yaml)
        if not LayerSets(old_yaml, "ppo_adapter.policy"):
            # Written before scenarios named their policy: its LMPC episodes ran the sweep's
            # --policy, which the files do not record reliably; the command resuming it
            # vouches for the policy.
            old.ppo_adapter.policy = LoadScenario(data=new_yaml).ppo_adapter.policy
        return DumpScenario(old) == new_yaml
    except ConfigError:  # A key that no longer exists: not the same scenario.
        return False


def _write_manifest(out: Path, config: SweepConfig, scenario_yaml: str) -> None:
    from pydrake.common.yaml import yaml_dump_typed
    write_atomic(out / "sweep.yaml", yaml_dump_typed(config))
    write_atomic(out / "scenario.yaml", scenario_yaml)


# ------------------------------------------------------------------------------ progress
def _format_seconds(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    return str(datetime.timedelta(seconds=round(seconds)))


class SweepProgress:
    """A progress bar with ETA on stderr: tqdm when installed, else one line per episode."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.done, self.errors = total, 0, 0
        self.start = time.perf_counter()
        self._enabled = enabled and total > 0
        self._bar = None
        if self._enabled:
            try:
                from tqdm import tqdm
                self._bar = tqdm(total=total, unit="episode", file=sys.stderr,
                                 dynamic_ncols=True, desc="sweep")
            except ImportError:
                self._bar = None

    def update(self, summary: dict) -> None:
        self.done += 1
        self.errors += summary.get("status") == "error"
        if not self._enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(f"{summary['episode_id']}: {summary['status']}; "
                                      f"{self.errors} errors", refresh=False)
            self._bar.update(1)
            return
        elapsed = time.perf_counter() - self.start
        eta = elapsed / self.done * (self.total - self.done)
        print(f"sweep: {self.done}/{self.total} episodes ({self.errors} errors), "
              f"elapsed {_format_seconds(elapsed)}, ETA {_format_seconds(eta)}; "
              f"{summary['episode_id']}: {summary['status']}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


# ------------------------------------------------------------------------------ backends
def _sigterm_as_interrupt():
    """Makes SIGTERM raise KeyboardInterrupt (as Ctrl-C does) in the main thread, so a
    terminated sweep stops its workers and records the run; returns the restorer."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    return lambda: signal.signal(signal.SIGTERM, previous)


def _exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """Worker initializer: a daemon thread that ends this worker once its parent (the
    sweep) is gone, however it ended (even SIGKILL), so no orphan keeps computing."""
    import threading

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    """Stops the pool's processes now (the episodes in flight are lost, not recorded)."""
    processes = list(getattr(pool, "_processes", {}).values())  # no public API in 3.11
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=5)


def _run_local(tasks, workers: int, episode_fn, on_result) -> None:
    """Runs `tasks` on `workers` spawned processes, at most `workers` in flight.

    A worker process that dies (a crash in native code) breaks the pool: the episodes in
    flight are recorded as errors (retried by the next run) and a fresh pool takes the rest.
    An interrupt (Ctrl-C, SIGTERM) stops the workers at once; a worker whose sweep dies
    (SIGKILL) stops by itself (`_exit_with_parent`).
    """
    context = multiprocessing.get_context("spawn")
    queue = deque(tasks)
    while queue:
        with ProcessPoolExecutor(max_workers=min(workers, len(queue)), mp_context=context,
                                 initializer=_exit_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            try:
                _drain(pool, queue, workers, episode_fn, on_result)
            except BaseException:
                _terminate_workers(pool)
                raise


def _drain(pool, queue, workers: int, episode_fn, on_result) -> None:
    """Feeds `queue` to `pool` until it is empty or the pool breaks."""
    in_flight, broken = {}, False
    while in_flight or (queue and not broken):
        while queue and not broken and len(in_flight) < workers:
            task = queue.popleft()
            try:
                in_flight[pool.submit(episode_fn, task)] = (task, time.perf_counter())
            except BrokenProcessPool:
                queue.appendleft(task)
                broken = True
        done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
        for future in done:
            task, started = in_flight.pop(future)
            try:
                result = future.result()
            except BrokenProcessPool as e:
                broken = True
                result = error_result(task, RuntimeError(
                    f"the worker process died while this episode ran ({e})"),
                    started=started)
            except Exception as e:  # noqa: BLE001 - e.g. an unpicklable result.
                result = error_result(task, e, started=started)
            on_result(result)


def _run_ray(tasks, workers: int, address: str, episode_fn, on_result) -> None:
    """Runs `tasks` as Ray tasks (one CPU each): at most `workers` at a time on a local Ray,
    one per CPU of the cluster at `address`."""
    with ray_session(address, workers) as ray:
        remote = ray.remote(num_cpus=1, max_retries=0)(episode_fn)
        capacity = max(1, int(ray.cluster_resources().get("CPU", workers)))
        if not address:  # A local Ray (maybe the caller's, larger): at most `workers`.
            capacity = min(capacity, workers)
        queue, in_flight = deque(tasks), {}
        while queue or in_flight:
            while queue and len(in_flight) < capacity:
                task = queue.popleft()
                in_flight[remote.remote(task)] = (task, time.perf_counter())
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                task, started = in_flight.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as e:  # noqa: BLE001 - RayTaskError, WorkerCrashedError...
                    result = error_result(task, e, started=started)
                on_result(result)


# ------------------------------------------------------------------------------ sweep
@dc.dataclass
class SweepResult:
    """What one `run_sweep` call did.

    Attributes:
        out: the sweep directory.
        planned: every episode id of the config.
        ran: ids run by this call, in completion order.
        skipped: ids already finished before this call.
        errors: ids of this call that raised.
        wall_time_s: wall time of this call.
        report_files: the report's files (empty with ``report=False``).
    """

    out: Path
    planned: list[str]
    ran: list[str]
    skipped: list[str]
    errors: list[str]
    wall_time_s: float
    report_files: list


def run_sweep(config: SweepConfig, *, report: bool = True, progress: bool = True,
              episode_fn=run_sweep_episode) -> SweepResult:
    """Runs the missing episodes of `config`, then builds the report.

    Args:
        config: the sweep.
        report: build table.md, table.csv and figures/ at the end.
        progress: show the progress bar on stderr.
        episode_fn: the worker function (picklable, top-level; tests inject failures).

    Raises:
        ConfigError: a bad config value, an unwritable directory, or a directory holding
            an incompatible sweep.
    """
    started = time.perf_counter()
    started_at = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    config.validate()
    from dart_drake.scenario import DumpScenario
    base = base_scenario(config)
    tasks = plan_episodes(config, base)
    out = Path(config.out)
    episodes = _prepare_out_dir(out)
    scenario_yaml = DumpScenario(base)
    _check_resumable(out, config, scenario_yaml)
    _write_manifest(out, config, scenario_yaml)

    _recover_journal(out)
    skipped = [t.episode_id for t in tasks if is_finished(episodes, t.episode_id)]
    done_before = set(skipped)
    pending = [t for t in tasks if t.episode_id not in done_before]
    if config.max_episodes:
        pending = pending[:config.max_episodes]
    ran, errors = [], []
    bar = SweepProgress(len(pending), enabled=progress)

    # The code this invocation runs is the code at its start (workers import it then):
    # its commit is taken now, and the record says if the checkout changed meanwhile.
    code = git_state()
    host = machine()  # the driver's; local workers inherit its environment

    def record(interrupted: bool) -> dict:
        return {"started": started_at,
                "finished": datetime.datetime.now().astimezone().isoformat(
                    timespec="seconds"),
                "wall_time_s": time.perf_counter() - started, "ran": len(ran),
                "skipped": len(skipped), "errors": len(errors), "pending": len(pending),
                "interrupted": interrupted, "backend": config.backend,
                "workers": config.workers, "argv": sys.argv[1:], **code, "machine": host}

    journal = out / RUNNING_FILE

    def write_journal() -> None:
        write_json(journal, {**record(True), "pid": os.getpid(),
                             "host": socket.gethostname()}, "sweep journal")

    def on_result(result: EpisodeResult) -> None:
        write_result(episodes, result)
        ran.append(result.summary["episode_id"])
        if result.summary.get("status") == "error":
            errors.append(result.summary["episode_id"])
        write_journal()
        bar.update(result.summary)

    write_journal()
    interrupted = True
    restore = _sigterm_as_interrupt()
    try:
        if pending:
            if config.backend == "ray":
                _run_ray(pending, config.workers, config.ray_address, episode_fn, on_result)
            else:
                _run_local(pending, config.workers, episode_fn, on_result)
        interrupted = False
    finally:
        restore()
        bar.close()
        final = {**record(interrupted), "git_changed_during_run": git_state() != code}
        with open(out / "runs.jsonl", "a") as f:
            f.write(json.dumps(final) + "\n")
        journal.unlink(missing_ok=True)
    report_files = []
    if report:
        from dart_drake.evaluation.report import build_report
        report_files = build_report(out)
    return SweepResult(out=out, planned=[t.episode_id for t in tasks], ran=ran,
                       skipped=skipped, errors=errors,
                       wall_time_s=time.perf_counter() - started, report_files=report_files)


# ------------------------------------------------------------------------------ bench
def bench_sweep(scenario, seconds: float = 5.0, episodes: int = 4,
                worker_counts=(1, 2), backend: str = "local") -> dict:
    """Episodes per minute of short sweep episodes on ``scenario.station`` per worker
    count, how far they scale, and the projected wall time of the paper's full sweep
    (`FULL_SWEEP_EPISODES` episodes of `FULL_SWEEP_SECONDS`) on that station.

    The same `episodes` episodes (goal-major: methods and shapes interleaved; pmpc and rmpc,
    and lmpc when the policy the scenario names exists) run once per worker count, each in a
    fresh directory, timed from the pool's start (worker start-up included). With
    ``backend="ray"`` they run as Ray tasks on one local Ray of ``max(worker_counts)`` CPUs,
    started once before the timing (its start-up is reported apart, ``ray_start_s``), at
    most that many tasks in flight. ``scaling_efficiency_N_workers`` is the speed-up over the
    first count divided by the ratio of the counts: 1 is linear scaling. The projection
    takes each episode of the first run as its build time + its simulation wall time scaled
    by `FULL_SWEEP_SECONDS` / `seconds` (unscaled for an episode that ended early: it would
    end as early in a full run), averaged, times `FULL_SWEEP_EPISODES`, divided by the
    measured speed-up of each worker count over the first.
    """
    import contextlib

    from dart_drake.controllers import policy_file
    from dart_drake.scenario import DumpScenario
    worker_counts = tuple(worker_counts)
    if seconds <= 0 or episodes < 1:
        raise ConfigError(f"bench sweep needs --seconds > 0 and --episodes >= 1, got "
                          f"{seconds!r}, {episodes!r}")
    if (not worker_counts or any(int(n) != n or n < 1 for n in worker_counts)
            or list(worker_counts) != sorted(set(worker_counts))):
        raise ConfigError(f"--workers must be increasing whole numbers >= 1, got "
                          f"{','.join(str(n) for n in worker_counts) or 'none'}")
    if backend not in BACKENDS:
        raise ConfigError(f"--backend must be one of {BACKENDS}, got {backend!r}")
    methods = ["pmpc", "rmpc"]
    try:
        policy_file(scenario)
        methods.append("lmpc")
    except ConfigError:  # No such policy: LMPC is left out of the timing.
        pass
    result = {"station": scenario.station, "episode_seconds": seconds,
              "episodes": episodes, "methods": ",".join(methods), "backend": backend,
              "worker_counts": ",".join(str(n) for n in worker_counts)}
    costs, rates, statuses = [], {}, {}
    first = worker_counts[0]
    with contextlib.ExitStack() as stack:
        if backend == "ray":
            check_ray_installed()
            started = time.perf_counter()
            stack.enter_context(ray_session("", max(worker_counts)))
            result["ray_start_s"] = time.perf_counter() - started
        tmp = stack.enter_context(tempfile.TemporaryDirectory(
            prefix="dart_drake_bench_sweep_"))
        scenario_file = Path(tmp) / "base.yaml"
        scenario_file.write_text(DumpScenario(scenario))
        for workers in worker_counts:
            config = SweepConfig(methods=methods, masses=[1.0], frictions=[0.1],
                                 goals=episodes, duration=seconds, station=scenario.station,
                                 workers=workers, out=str(Path(tmp) / f"w{workers}"),
                                 scenario=str(scenario_file), max_episodes=episodes,
                                 backend=backend)
            run = run_sweep(config, report=False, progress=False)
            rates[workers] = 60.0 * len(run.ran) / run.wall_time_s
            result[f"episodes_per_min_{_workers_label(workers)}"] = rates[workers]
            if workers == first:
                for name in run.ran:
                    s = read_json(run.out / "episodes" / f"{name}.json") or {}
                    statuses[s.get("status", "?")] = statuses.get(s.get("status", "?"), 0) + 1
                    if not s or s.get("status") == "error" or not s.get("sim_time_s"):
                        continue
                    # An episode that ended early (dropped) would end as early in a
                    # full-length run: only one that ran to the end is scaled up.
                    scale = (FULL_SWEEP_SECONDS / seconds if s["status"] == "ok"
                             else 1.0)
                    costs.append(s["build_time_s"] + s["wall_time_s"] * scale)
    result[f"statuses_{_workers_label(first)}"] = ",".join(
        f"{k}:{n}" for k, n in sorted(statuses.items()))
    mean_cost = float(np.mean(costs)) if costs else math.nan
    result["projected_episode_wall_s"] = mean_cost
    serial_h = FULL_SWEEP_EPISODES * mean_cost / 3600.0
    for workers in worker_counts:
        speedup = rates[workers] / rates[first]
        label = _workers_label(workers)
        if workers != first:
            result[f"scaling_efficiency_{label}"] = speedup / (workers / first)
        result[f"projected_full_sweep_h_{label}"] = serial_h / speedup
    result["full_sweep"] = (f"{FULL_SWEEP_EPISODES} episodes x {FULL_SWEEP_SECONDS:g} s on "
                            f"{scenario.station}")
    return result


def _workers_label(workers: int) -> str:
    return f"{workers}_worker{'s' if workers > 1 else ''}"
