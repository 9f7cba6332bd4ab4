"""The ``dart-drake`` command line.

Every command that simulates takes the scenario the same way: ``--scenario`` (a YAML file,
which starts from the default preset unless it names a ``base``, or a preset name), then
each ``--scenario-text`` YAML overlay in order, then the friendly flags (``--station``,
``--object``, ``--mass``, ...), which are overlays too; ``dart-drake scenario show`` with
the same options prints the result. Every bad input (unknown object, mass <= 0, goal off
the tray, broken YAML, ...) prints one line naming the field and the value and exits
with status 2.
"""

import argparse
import functools
import json
import math
import sys
import tempfile
from pathlib import Path

from dart_drake.files import check_writable, write_json, write_text
from dart_drake.grid import (
    EPISODE_SECONDS,
    FRICTIONS,
    GOAL_RADIUS,
    GOALS_PER_CONFIGURATION,
    MASSES,
)
from dart_drake.names import (
    CONTACT_APPROXIMATIONS,
    METHODS,
    PROTOCOLS,
    SHAPES,
    STATIONS,
    TEACHERS,
)
from dart_drake.ray_cluster import BACKENDS
from dart_drake.scenario import ConfigError

DESCRIPTION = ("DART on Drake: two arms tilt a tray to drive an object on it to a goal, with a "
               "learning-enhanced MPC. Simulating commands take the scenario as --scenario "
               "FILE|PRESET, then --scenario-text YAML overlays, then friendly flags (--object, "
               "--mass, ...); `dart-drake scenario show` prints the result. Bad input: one "
               "line naming the field and value, exit status 2.")
METHOD_HELP = ("pmpc: MPC on the physics model; pmpc_nominal: the same on the nominal model "
               "(model.nominal_friction), not adapted; rmpc: the same with its friction "
               "identified online by recursive least squares (friction_rls; with "
               "friction_rls.enabled false, the paper's residual RLS); lmpc: plus "
               "parameters adapted by the trained PPO policy (the scenario's "
               "ppo_adapter.policy, or --policy)")
PROTOCOL_HELP = ("given: every method's model has the object's parameters (as the "
                 "scenario's model block sets them); paper: the paper's protocol, rmpc and "
                 "lmpc start from the nominal model as pmpc_nominal does (default: the "
                 "scenario's model.protocol)")
POLICY_HELP = ("LMPC policy file written by `dart-drake train` (a path or a "
               "package://dart_drake/... URL) instead of the one the scenario names "
               "(ppo_adapter.policy: each preset names the policy trained for its adapter "
               "settings; the default preset the shipped assets/policies/lmpc_policy.pt)")
EPILOG = """\
examples:
  dart-drake run                                    the default episode -> results/run
  dart-drake run --station gimbal --object sphere --goal 0.08 0.05 --duration 6
  dart-drake run --scenario-text '{mpc: {horizon: 20}, estimator: {position_noise: 0.001}}'
  dart-drake run --meshcat --keep-serving           watch it live, then replay it
  dart-drake scenario show --scenario mine.yaml     the effective scenario, as YAML
  dart-drake plot results/run/episode.npz           redraw a saved episode's plots
"""


class _Lazy:
    """A value computed on first use: the presets and the default preset's values, as
    help-text parameters, load only when the help is printed."""

    def __init__(self, compute):
        self._compute, self._value, self._done = compute, None, False

    def get(self):
        if not self._done:
            self._value, self._done = self._compute(), True
        return self._value

    def __str__(self):
        return str(self.get())

    def __iter__(self):
        return iter(self.get())

    def __contains__(self, item):
        return item in self.get()

    def __len__(self):
        return len(self.get())

    def __getitem__(self, index):
        return self.get()[index]


class _ArgumentParser(argparse.ArgumentParser):
    """argparse with the CLI's error convention: one line on stderr, exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


class _Formatter(argparse.HelpFormatter):
    """Wider help columns than argparse's default; keeps the epilog's lines."""

    def __init__(self, prog):
        super().__init__(prog, max_help_position=32, width=100)

    def _fill_text(self, text, width, indent):
        if text.startswith("examples:"):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


@functools.cache
def _defaults():
    """The default preset: what the friendly flags' help quotes as their defaults."""
    from dart_drake.scenario import LoadScenario
    return LoadScenario("default")


def _presets() -> str:
    from dart_drake.scenario import ListPresets
    return ", ".join(ListPresets())


def _argument(group, *flags, lazy=None, **kwargs):
    """`group.add_argument`; `lazy` maps help-text parameters (``%(name)s``) to functions
    of the default preset, evaluated only when the help is printed."""
    action = group.add_argument(*flags, **kwargs)
    for name, compute in (lazy or {}).items():
        setattr(action, name, _Lazy(lambda compute=compute: compute(_defaults())))
    return action


def _goal_bounds(d) -> str:
    from dart_drake.scenario import reachable_half_extents
    hx, hy = reachable_half_extents(d)
    return f"|x| <= {hx:.3f}, |y| <= {hy:.3f}"


def _shape_sizes(d) -> str:
    from dart_drake.grid import SHAPE_SIZES
    (cube, _), (radius, length), (sphere, _) = (SHAPE_SIZES[s] for s in SHAPES)
    return (f"cube {100 * cube:g} cm edge, cylinder r {100 * radius:g} x {100 * length:g} cm "
            f"lying along x, sphere r {100 * sphere:g} cm")


# ------------------------------------------------------------------------------ scenario
def _add_scenario_file_args(g, what: str = "the scenario") -> None:
    """--scenario and --scenario-text into the argument group `g`."""
    _argument(g, "--scenario", default="default", metavar="FILE|PRESET",
              lazy={"presets": lambda d: _presets()},
              help="a scenario YAML file (it starts from the default preset unless it sets "
                   "base: PRESET, FILE or \"\" for the dataclass defaults) or a preset: "
                   "%(presets)s (default: default; `dart-drake scenario list` says what "
                   "each is)")
    g.add_argument("--scenario-text", action="append", default=[], metavar="YAML",
                   help=f"a YAML mapping laid over {what}, e.g. '{{mpc: {{horizon: 20}}, "
                        "object: {initial_yaw: 0.3}}'; repeatable, applied in order")


def _add_scenario_args(p: argparse.ArgumentParser, *, friendly: bool = False,
                       station_default: str | None = None) -> None:
    """--scenario, --scenario-text and --station; with `friendly` the object/goal flags."""
    g = p.add_argument_group(
        "scenario", "The scenario is --scenario, then each --scenario-text, then the flags "
                    "below; `dart-drake scenario show` with the same options prints it.")
    _add_scenario_file_args(g)
    station_text = (f"default: {station_default}, whatever the scenario says" if
                    station_default else "default: the scenario's, %(default_station)s")
    _argument(g, "--station", choices=STATIONS, metavar="STATION",
              lazy={"default_station": lambda d: d.station},
              help="dual_arm: two xArm7s holding the tray, the impedance QP turning the "
                   "tilt into torques (~1x real time); gimbal: the tray on a pitch-roll "
                   f"joint pair (fast) ({station_text})")
    _argument(g, "--protocol", choices=PROTOCOLS, metavar="PROTOCOL", help=PROTOCOL_HELP)
    if not friendly:
        return
    _argument(g, "--object", choices=SHAPES,
              lazy={"sizes": _shape_sizes, "shape": lambda d: d.object.shape},
              help="the object; a new shape gets its paper size: %(sizes)s (default: the "
                   "scenario's, %(shape)s)")
    _argument(g, "--mass", type=float, metavar="KG", lazy={"mass": lambda d: d.object.mass},
              help="object mass, kg, > 0 (default: the scenario's, %(mass)s)")
    _argument(g, "--friction", type=float, metavar="MU",
              lazy={"mu": lambda d: d.object.friction},
              help="object-tray Coulomb friction coefficient, >= 0 (default: the scenario's, "
                   f"%(mu)s; the paper's grid: {', '.join(map(str, FRICTIONS))})")
    _argument(g, "--goal", type=float, nargs=2, metavar=("X", "Y"),
              lazy={"bounds": _goal_bounds, "goal": lambda d: f"{d.goal[0]:g} {d.goal[1]:g}",
                    "long": lambda d: f"{100 * d.tray.size[0]:g}",
                    "short": lambda d: f"{100 * d.tray.size[1]:g}"},
              help="goal of the object's centre in the tray frame, m: x along the tray's "
                   "%(long)s cm side (towards the right arm), y along its %(short)s cm side; "
                   "it must leave the object on the tray: %(bounds)s for the paper's objects "
                   "(default: the scenario's, %(goal)s; the paper's goals lie 0.08-0.12 m "
                   "from the centre)")
    _argument(g, "--duration", type=float, metavar="S",
              lazy={"seconds": lambda d: f"{d.duration:g}"},
              help="simulated seconds, > 0 (default: the scenario's, %(seconds)s)")
    _argument(g, "--seed", type=int, metavar="N", lazy={"seed_value": lambda d: d.seed},
              help="the episode's random seed (estimator noise, injected faults) (default: "
                   "the scenario's, %(seed_value)s)")


def _flag_overlay(args, station_default: str | None = None) -> dict:
    """The friendly flags as a scenario overlay (a nested mapping)."""
    overlay, obj = {}, {}
    station = getattr(args, "station", None)
    if station is None and station_default is not None:
        station = station_default
    if station is not None:
        overlay["station"] = station
    if getattr(args, "protocol", None) is not None:
        overlay["model"] = {"protocol": args.protocol}
    for flag, key in (("object", "shape"), ("mass", "mass"), ("friction", "friction")):
        value = getattr(args, flag, None)
        if value is not None:
            obj[key] = value
    if obj:
        overlay["object"] = obj
    if getattr(args, "goal", None) is not None:
        overlay["goal"] = list(args.goal)
    for key in ("duration", "seed"):
        if getattr(args, key, None) is not None:
            overlay[key] = getattr(args, key)
    if getattr(args, "policy", None):
        overlay["ppo_adapter"] = {"policy": args.policy}
    return overlay


def _note_dump_fields(filename) -> None:
    """One line on stderr when `filename` is a scenario dump written before some of today's
    fields existed: those take today's defaults (`DumpMissingFields`)."""
    from dart_drake.scenario import DumpMissingFields
    if filename is None:
        return
    missing = DumpMissingFields(filename)
    if missing:
        values = ", ".join(f"{name}={value!r}" for name, value in missing)
        print(f"note: {filename} is a scenario dump without {len(missing)} field(s) added "
              f"since it was written; they take today's defaults: {values} "
              "(give --scenario-text to set them)", file=sys.stderr)


def _load(args, *, station_default: str | None = None):
    """The effective scenario: file, then --scenario-text overlays, then the flags."""
    from dart_drake.scenario import LoadScenario, ScenarioOverlay
    texts = list(getattr(args, "scenario_text", []) or [])
    flags = _flag_overlay(args, station_default)
    if flags:
        texts.append(ScenarioOverlay(flags))
    scenario = LoadScenario(args.scenario, scenario_text=texts)
    _note_dump_fields(args.scenario)
    return scenario


def _scenario_file_for_workers(args, scenario, folder: Path) -> str:
    """What to hand commands that load the scenario by name in worker processes (sweep,
    train): the --scenario itself, or with overlays the effective scenario written to
    ``folder/base_scenario.yaml``."""
    if not getattr(args, "scenario_text", None):
        return args.scenario
    from dart_drake.scenario import DumpScenario
    path = write_text(Path(folder) / "base_scenario.yaml", DumpScenario(scenario),
                      "the effective scenario")
    print(f"wrote {path} (the scenario with --scenario-text)")
    return str(path)


def _write_json(path, data) -> None:
    """The --json file, when one was asked for."""
    if path:
        print(f"wrote {write_json(path, data, '--json file')}")


def _check_policy(policy, methods) -> None:
    """--policy only with lmpc, and only a file that can be a policy (a torch zip). It
    overrides the scenario's ``ppo_adapter.policy`` (`_flag_overlay`)."""
    if not policy:
        return
    if "lmpc" not in methods:
        raise ConfigError(f"--policy {policy!r} is only used by --method lmpc (this runs "
                          f"{', '.join(methods)})")
    from dart_drake.controllers import resolve_policy
    path = resolve_policy(policy, "--policy")
    if path is None:  # The identifier teacher: no file.
        return
    with open(path, "rb") as f:
        head = f.read(4)
    if head != b"PK\x03\x04":
        raise ConfigError(f"--policy {policy!r} is not a policy file: it cannot be a "
                          f"safe (weights-only) torch file, which is a zip archive such "
                          f"as `dart-drake train` writes (e.g. "
                          f"assets/policies/lmpc_policy.pt)")


# ------------------------------------------------------------------------------ run
def cmd_run(args) -> int:
    from dart_drake.evaluation.run_report import run_and_report
    _check_policy(args.policy, [args.method])
    scenario = _load(args)
    if args.method == "lmpc":  # A policy file that is not there is bad input, said first.
        from dart_drake.controllers import policy_file
        policy_file(scenario)
    check_writable(args.json, "--json file")
    check_writable(args.record, "--record file")
    window = args.contact_window
    if window is not None and not (math.isfinite(window[0]) and math.isfinite(window[1])
                                   and 0.0 <= window[0] < window[1]):
        raise ConfigError(f"--contact-window must be T0 T1 with 0 <= T0 < T1 (s), got "
                          f"{window[0]:g} {window[1]:g}")
    if window is not None and scenario.object.shape == "sphere":
        raise ConfigError("--contact-window measures a sliding contact, and a sphere "
                          "(object.shape: sphere) rolls without slipping: use a cube or a "
                          "cylinder")
    summary = run_and_report(scenario, method=args.method, out_dir=Path(args.out),
                             meshcat=args.meshcat, record=args.record,
                             keep_serving=args.keep_serving, contact_window=window)
    _write_json(args.json, summary)
    return 0 if summary["status"] == "ok" else 1


# ------------------------------------------------------------------------------ scenario
def cmd_scenario_show(args) -> int:
    from dart_drake.scenario import DumpScenario
    scenario = _load(args)
    layers = [f"--scenario {args.scenario}"]
    layers += [f"--scenario-text {t!r}" for t in args.scenario_text]
    flags = _flag_overlay(args)
    if flags:
        layers.append(f"flags {json.dumps(flags)}")
    text = (f"# The effective scenario of: {' + '.join(layers)}\n"
            f"# (every value explicit: `base: ''`; load it with --scenario FILE)\n"
            f"{DumpScenario(scenario)}")
    if args.out:
        print(f"wrote {write_text(args.out, text, '--out file')}")
    else:
        print(text, end="")
    return 0


def cmd_scenario_list(args) -> int:
    from dart_drake.scenario import ListPresets, scenarios_dir
    presets = ListPresets()
    width = max(map(len, presets))
    for name, purpose in presets.items():
        print(f"{name:<{width}s}  {purpose}")
    print(f"\n(files in {scenarios_dir()}; `dart-drake scenario show --scenario NAME` "
          f"prints one in full)")
    return 0


# ------------------------------------------------------------------------------ diagram
def cmd_diagram(args) -> int:
    from dart_drake.evaluation.inspection import write_diagram
    scenario = _load(args)
    files, note = write_diagram(scenario, Path(args.out), method=args.method,
                                max_depth=args.max_depth)
    for f in files:
        print(f"wrote {f}")
    if note:
        print(note)
    return 0


# ------------------------------------------------------------------------------ plot
def cmd_plot(args) -> int:
    from dart_drake.episode import EpisodeLog
    from dart_drake.evaluation.plots import plot_episode
    path = Path(args.episode)
    if not path.is_file():
        raise ConfigError(f"episode log {str(path)!r} not found (`dart-drake run` writes "
                          f"DIR/episode.npz)")
    try:
        log = EpisodeLog.load(path)
    except Exception as e:  # noqa: BLE001 - any failure: not an episode log.
        raise ConfigError(f"{str(path)!r} is not an episode log (an .npz `dart-drake run` "
                          f"or EpisodeLog.save writes): {type(e).__name__}: {e}") from e
    out = Path(args.out) if args.out else path.parent
    try:
        files = plot_episode(log, out)
    except OSError as e:
        raise ConfigError(f"--out directory {str(out)!r} is not writable: {e}") from e
    for f in files:
        print(f"wrote {f}")
    return 0


# ------------------------------------------------------------------------------ bench
def _print_figures(result: dict) -> None:
    for key, value in result.items():
        print(f"{key:>28s}: {value:.4g}" if isinstance(value, float) else
              f"{key:>28s}: {value}")


def cmd_bench_station(args) -> int:
    from dart_drake.evaluation import benchmarks
    check_writable(args.json, "--json file")
    result = benchmarks.bench_station(_load(args), seconds=args.seconds)
    _print_figures(result)
    _write_json(args.json, result)
    return 0


def cmd_bench_contact(args) -> int:
    from dart_drake.evaluation import benchmarks
    check_writable(args.json, "--json file")
    approximations = _list_arg("--approximations", args.approximations)
    for name in approximations:
        if name not in CONTACT_APPROXIMATIONS:
            raise ConfigError(f"--approximations: {name!r} is not one of "
                              f"{', '.join(CONTACT_APPROXIMATIONS)}")
    result = benchmarks.bench_contact(_load(args), approximations=approximations)
    _print_figures(result)
    _write_json(args.json, result)
    return 0


def cmd_bench_identifier(args) -> int:
    from dart_drake.evaluation import benchmarks
    check_writable(args.json, "--json file")
    for name in ("goals", "seconds"):
        value = getattr(args, name)
        if not value > 0:
            raise ConfigError(f"--{name} must be > 0, got {value!r}")
    objects = _list_arg("--objects", args.objects) or ["cube", "cylinder"]
    for name in objects:
        if name not in ("cube", "cylinder"):
            raise ConfigError(f"--objects: {name!r} is not cube or cylinder (friction does "
                              f"not enter the sphere's model)")
    masses = _list_arg("--masses", args.masses, float) or [1.0, 2.0]
    frictions = _list_arg("--frictions", args.frictions, float) or [0.05, 0.1, 0.2]
    for flag, values in (("--masses", masses), ("--frictions", frictions)):
        for value in values:
            if not value > 0:
                raise ConfigError(f"{flag}: each value must be > 0, got {value!r}")
    cases = [(shape, mass, mu) for shape in objects for mass in masses for mu in frictions]
    result = benchmarks.bench_identifier(_load(args), goals=args.goals, seed=args.seed,
                                         seconds=args.seconds, cases=cases)
    _print_figures(result)
    _write_json(args.json, result)
    return 0


def cmd_bench_mpc(args) -> int:
    from dart_drake.evaluation import benchmarks
    check_writable(args.json, "--json file")
    result = benchmarks.bench_mpc(_load(args), seconds=args.seconds, method=args.method)
    _print_figures(result)
    _write_json(args.json, result)
    return 0


def cmd_bench_sweep(args) -> int:
    from dart_drake.evaluation.sweep import bench_sweep
    check_writable(args.json, "--json file")
    result = bench_sweep(_load(args), seconds=args.seconds, episodes=args.episodes,
                         worker_counts=_list_arg("--workers", args.workers, int),
                         backend=args.backend)
    _print_figures(result)
    _write_json(args.json, result)
    return 0


def cmd_bench_train(args) -> int:
    from dart_drake.rl.train import bench_train
    check_writable(args.json, "--json file")
    _check_policy(args.policy, ["lmpc"])
    scenario = _load(args)  # --policy is in it (`_flag_overlay`).
    with tempfile.TemporaryDirectory(prefix="dart_drake_bench_") as tmp:
        scenario_file = args.scenario
        if args.scenario_text or args.policy:
            from dart_drake.scenario import DumpScenario
            scenario_file = str(Path(tmp) / "scenario.yaml")
            Path(scenario_file).write_text(DumpScenario(scenario))
        result = bench_train(scenario_file, seconds=args.seconds,
                             worker_counts=_list_arg("--workers", args.workers, int))
    _print_figures(result)
    _write_json(args.json, result)
    return 0


def cmd_bench_robustness(args) -> int:
    from dart_drake.evaluation.robustness import (
        CONDITIONS,
        RobustnessDurations,
        format_table,
        run_robustness,
    )
    check_writable(args.json, "--json file")
    _check_policy(args.policy, args.methods or METHODS)
    # The cheap station unless asked for (the suite is long), whatever the scenario says;
    # --policy is in it (`_flag_overlay`).
    scenario = _load(args, station_default="gimbal")
    durations = RobustnessDurations.quick() if args.quick else RobustnessDurations()
    for name, value in (("single", args.duration), ("sequence", args.sequence_duration)):
        if value is not None:
            setattr(durations, name, value)
    conditions = args.conditions.split(",") if args.conditions else None
    for c in conditions or ():
        if c not in CONDITIONS:
            raise ConfigError(f"--conditions: {c!r} is not one of {', '.join(CONDITIONS)}")
    result = run_robustness(scenario, methods=args.methods, conditions=conditions,
                            durations=durations,
                            progress=lambda text: print(f"running {text}", file=sys.stderr))
    result["quick"] = bool(args.quick)
    result["table"] = format_table(result)
    print(result["table"])
    _write_json(args.json, result)
    return 0


# ------------------------------------------------------------------------------ sweep
def _list_arg(flag: str, text, convert=str):
    """A comma-separated flag value as a list (None when the flag was not given)."""
    if text is None:
        return None
    values = []
    for item in (item.strip() for item in text.split(",")):
        try:
            values.append(convert(item))
        except ValueError:
            raise ConfigError(f"{flag}: {item!r} is not a number") from None
    return [v for v in values if v != ""]


def cmd_sweep(args) -> int:
    from dart_drake.evaluation.sweep import SweepConfig, check_resumable, run_sweep
    _check_policy(args.policy, _list_arg("--methods", args.methods) or METHODS)
    config = SweepConfig.create(
        quick=args.quick, methods=_list_arg("--methods", args.methods),
        objects=_list_arg("--objects", args.objects),
        masses=_list_arg("--masses", args.masses, float),
        frictions=_list_arg("--frictions", args.frictions, float), goals=args.goals,
        radius=list(args.radius) if args.radius else None,
        goal_angles=_list_arg("--goal-angles", args.goal_angles, float), seed=args.seed,
        duration=args.duration, station=args.station, workers=args.workers, out=args.out,
        backend=args.backend, ray_address=args.ray_address, scenario=args.scenario,
        policy=args.policy, max_episodes=args.max_episodes, log_rate_hz=args.log_rate)
    config.validate()
    _note_dump_fields(args.scenario)
    if args.protocol:
        args.scenario_text = [*(args.scenario_text or []),
                              f"{{model: {{protocol: {args.protocol}}}}}"]
    if not args.scenario_text:
        check_resumable(config)  # before anything is written into the directory
    else:
        from dart_drake.scenario import DumpScenario, LoadScenario
        scenario = LoadScenario(args.scenario, scenario_text=args.scenario_text)
        # A directory holding another sweep keeps its base_scenario.yaml: checked first.
        check_resumable(config, DumpScenario(scenario))
        config.scenario = _scenario_file_for_workers(args, scenario, Path(config.out))
    result = run_sweep(config)
    print(f"{len(result.ran)} episodes run ({len(result.errors)} errors), "
          f"{len(result.skipped)} already done, of {len(result.planned)}; "
          f"{result.wall_time_s:.1f} s")
    for f in result.report_files:
        print(f"wrote {f}")
    return 0


def cmd_report(args) -> int:
    from dart_drake.evaluation.report import build_report, check_report
    if args.check:
        problems = check_report(Path(args.dir))
        for line in problems:
            print(line, file=sys.stderr)
        if not problems:
            print(f"{args.dir}: table.md and table.csv match the episode files")
        return 1 if problems else 0
    for f in build_report(Path(args.dir)):
        print(f"wrote {f}")
    return 0


# ------------------------------------------------------------------------------ policy
def _policy_arg(text: str, field: str):
    """A policy path or package://dart_drake/... URL, as the scenario's ppo_adapter.policy."""
    if text.startswith("package://"):
        from dart_drake.parser import resolve_package_url
        try:
            return resolve_package_url(text)
        except ValueError as e:
            raise ConfigError(f"{field}: {e}") from e
    return Path(text)


def cmd_policy_show(args) -> int:
    from dart_drake.systems.policy import load_policy
    policy = load_policy(_policy_arg(args.policy, "POLICY"))
    meta = policy.metadata
    recipe = policy.provenance
    print(f"policy: {policy.path}")
    print(f"adapts: {', '.join(meta['parameter_names'])} (obs_dim {meta['obs_dim']}, "
          f"hidden {meta['hidden_sizes']} {meta['activation']})")
    if recipe is None:
        print("recipe: none recorded (a file written before `dart-drake train` recorded it)")
        return 0
    command = recipe.get("command")
    print(f"command: {' '.join(command) if command else 'not recorded'}")
    dirty = recipe.get("git_dirty")
    print(f"commit: {recipe.get('git_commit', 'unknown')}"
          f"{' (uncommitted changes)' if dirty else ''}")
    machine = recipe.get("machine")
    print("machine: " + (", ".join(f"{k} {v}" for k, v in machine.items()) if machine else
                         "not recorded (recipes record it since 399d0eb)"))
    versions = recipe.get("versions") or {}
    print("versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()))
    return 0


def cmd_policy_compare(args) -> int:
    from dart_drake.systems.policy import compare_policies
    if args.samples < 1:
        raise ConfigError(f"--samples must be >= 1, got {args.samples}")
    if not (math.isfinite(args.bound) and args.bound > 0):
        raise ConfigError(f"--bound must be positive and finite, got {args.bound}")
    result = compare_policies(_policy_arg(args.a, "POLICY_A"), _policy_arg(args.b, "POLICY_B"),
                              samples=args.samples, seed=args.seed, bound=args.bound)
    _print_figures(result)
    return 0


# ------------------------------------------------------------------------------ train
def cmd_train(args) -> int:
    import dataclasses as dc

    from dart_drake.rl.train import TrainConfig, smoke_config, train
    config = smoke_config() if args.smoke else TrainConfig()
    overrides = {k: v for k, v in (("timesteps", args.timesteps), ("workers", args.workers),
                                   ("seed", args.seed),
                                   ("max_wall_minutes", args.max_minutes),
                                   ("episode_seconds", args.episode_seconds),
                                   ("reward_w_psi", args.reward_w_psi),
                                   ("reward_w_fine", args.reward_w_fine),
                                   ("reward_w_fit", args.reward_w_fit),
                                   ("backend", args.backend),
                                   ("ray_address", args.ray_address),
                                   ("teacher", args.teacher), ("bc_steps", args.bc_steps),
                                   ("learning_rate", args.learning_rate),
                                   ("ent_coef", args.ent_coef))
                 if v is not None}
    config = dc.replace(config, **overrides)
    config.validate()
    scenario = _load(args)  # Bad input is reported before anything starts.
    if config.teacher == "identifier" and not scenario.ppo_adapter.identifier:
        raise ConfigError("--teacher identifier needs an adapter that observes the identifier "
                          "(ppo_adapter.identifier: true, e.g. --scenario lmpc_v10); this "
                          "scenario's has ppo_adapter.identifier false")
    scenario_file = _scenario_file_for_workers(args, scenario, Path(args.out))
    summary = train(config, Path(args.out), scenario_file=scenario_file, resume=args.resume,
                    command=args.command_line)
    print(f"trained {summary['timesteps']} steps in {summary['wall_time_s']:.1f} s; "
          f"policy: {summary['policy']}")
    return 0


# ------------------------------------------------------------------------------ parser
def _version() -> str:
    from importlib import metadata

    from dart_drake import __version__
    try:
        drake = metadata.version("drake")
    except metadata.PackageNotFoundError:
        drake = "unknown"
    return f"dart-drake {__version__} (drake {drake}, Python {sys.version.split()[0]})"


def _json_arg(p, what="the figures") -> None:
    p.add_argument("--json", metavar="FILE", help=f"also write {what} as JSON to FILE "
                                                  f"(checked before anything runs)")


def _add_bench(sub) -> None:
    bench = sub.add_parser(
        "bench", help="benchmarks that print figures (station, contact, mpc, sweep, "
                      "robustness, train)", formatter_class=_Formatter,
        description="Benchmarks that print figures; each has its own options "
                    "(`dart-drake bench NAME --help`).")
    which = bench.add_subparsers(dest="benchmark", metavar="NAME", parser_class=_ArgumentParser)
    bench.set_defaults(func=lambda args: _print_help(bench))

    p = which.add_parser("station", formatter_class=_Formatter,
                         help="the dual-arm station's real-time factor holding the tray, "
                              "the QP's update time, the gimbal's real-time factor")
    _add_scenario_args(p)
    p.add_argument("--seconds", type=float, default=5.0, metavar="S",
                   help="simulated seconds per measurement (default: 5)")
    _json_arg(p)
    p.set_defaults(func=cmd_bench_station)

    p = which.add_parser("contact", formatter_class=_Formatter,
                         help="each discrete contact approximation's friction on an object "
                              "sliding down the tilted tray (gimbal): contacts lost, friction "
                              "per mu, the identifier's reading")
    _add_scenario_file_args(p.add_argument_group("scenario"))
    p.add_argument("--approximations", default=",".join(CONTACT_APPROXIMATIONS),
                   metavar="A,B",
                   help="comma-separated, of " + ", ".join(CONTACT_APPROXIMATIONS)
                        + " (default: all)")
    _json_arg(p)
    p.set_defaults(func=cmd_bench_contact)

    p = which.add_parser("identifier", formatter_class=_Formatter,
                         help="the friction identifier's reading at the end of RMPC "
                              "episodes (cubes and cylinders, the paper's masses and "
                              "frictions), with and without the tray's own acceleration")
    _add_scenario_args(p, station_default="dual_arm")
    p.add_argument("--goals", type=int, default=2, metavar="N",
                   help="goals per configuration (default: 2)")
    p.add_argument("--seed", type=int, default=9411, metavar="N",
                   help="goal seed, as the sweep's (default: 9411, a development seed)")
    p.add_argument("--seconds", type=float, default=5.0, metavar="S",
                   help="simulated seconds per episode (default: 5)")
    p.add_argument("--objects", metavar="A,B", help="cube, cylinder (default: both)")
    p.add_argument("--masses", metavar="KG,KG", help="comma-separated kg (default: 1,2)")
    p.add_argument("--frictions", metavar="MU,MU",
                   help="comma-separated (default: 0.05,0.1,0.2)")
    _json_arg(p)
    p.set_defaults(func=cmd_bench_identifier)

    p = which.add_parser("mpc", formatter_class=_Formatter,
                         help="one episode's MPC solve times and loop real-time factor; "
                              "the same program in CasADi + Ipopt")
    _add_scenario_args(p)
    p.add_argument("--method", default="pmpc", choices=METHODS, metavar="METHOD",
                   help=f"{METHOD_HELP} (default: pmpc)")
    p.add_argument("--seconds", type=float, default=5.0, metavar="S",
                   help="simulated seconds of the episode (default: 5)")
    _json_arg(p)
    p.set_defaults(func=cmd_bench_mpc)

    p = which.add_parser("sweep", formatter_class=_Formatter,
                         help="sweep episodes per minute per worker count, the scaling "
                              "efficiency and the projected wall time of the full sweep")
    _add_scenario_args(p)
    p.add_argument("--seconds", type=float, default=5.0, metavar="S",
                   help="simulated seconds per episode (default: 5)")
    p.add_argument("--episodes", type=int, default=4, metavar="N",
                   help="episodes per worker count (default: 4)")
    p.add_argument("--workers", default="1,2", metavar="N,N",
                   help="worker counts to time, increasing (default: 1,2)")
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local: worker processes; ray: Ray tasks on one local Ray "
                        "(`pip install -e '.[ray]'`), started before the timing "
                        "(default: local)")
    _json_arg(p)
    p.set_defaults(func=cmd_bench_sweep)

    p = which.add_parser("robustness", formatter_class=_Formatter,
                         help="steady-state error and settling time of each method under "
                              "noise, delay, a push, model errors and goal sequences")
    _add_scenario_args(p, station_default="gimbal")
    p.add_argument("--methods", nargs="+", choices=METHODS, metavar="METHOD",
                   help="some of pmpc pmpc_nominal rmpc lmpc (default: pmpc rmpc lmpc; "
                        "lmpc is n/a without a policy)")
    p.add_argument("--conditions", metavar="A,B,...",
                   help="comma-separated conditions (default: all; long_run only on "
                        "dual_arm)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="single-goal episode length, s (default: 10; --quick: 2)")
    p.add_argument("--sequence-duration", type=float, metavar="S",
                   help="goal-sequence episode length, s (default: 60; --quick: 7.5)")
    p.add_argument("--quick", action="store_true",
                   help="short episodes: a smoke run, not a measurement")
    p.add_argument("--policy", metavar="FILE", help=POLICY_HELP)
    _json_arg(p, "the table and rows")
    p.set_defaults(func=cmd_bench_robustness)

    p = which.add_parser("train", formatter_class=_Formatter,
                         help="the training env's steps per second per worker count "
                              "and the LMPC loop's real-time factor")
    _add_scenario_file_args(p.add_argument_group("scenario"))
    p.add_argument("--seconds", type=float, default=5.0, metavar="S",
                   help="simulated seconds of the LMPC episode (default: 5)")
    p.add_argument("--workers", default="1,2", metavar="N,N",
                   help="worker counts to time, increasing from 1 (default: 1,2)")
    p.add_argument("--policy", metavar="FILE", help=POLICY_HELP)
    _json_arg(p)
    p.set_defaults(func=cmd_bench_train)


def _print_help(parser) -> int:
    parser.print_help()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="dart-drake", formatter_class=_Formatter, epilog=EPILOG,
        description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=_version())
    parser.set_defaults(func=lambda args: _print_help(parser))
    sub = parser.add_subparsers(dest="command", metavar="COMMAND",
                                parser_class=_ArgumentParser)

    run = sub.add_parser(
        "run", formatter_class=_Formatter,
        help="one closed-loop episode: metrics, plots, summary.json, optional viewer",
        description="Runs one closed-loop episode. Prints a start line, progress (stderr) "
                    "and the metrics; writes episode.npz, summary.json and error/tilt/path "
                    "plots into --out. Exit status 0 when the episode ends ok, 1 when the "
                    "object was dropped or the simulation failed, 2 on bad input.")
    run.add_argument("--method", default="pmpc", choices=METHODS, metavar="METHOD",
                     help=f"{METHOD_HELP} (default: pmpc)")
    run.add_argument("--policy", metavar="FILE",
                     help=f"{POLICY_HELP}; only with --method lmpc")
    _add_scenario_args(run, friendly=True)
    o = run.add_argument_group("output")
    o.add_argument("--out", default="results/run", metavar="DIR",
                   help="output directory: episode.npz, summary.json, error.png, tilt.png, "
                        "path.png (default: results/run)")
    o.add_argument("--json", metavar="FILE",
                   help="also write the summary to FILE (checked before the episode runs)")
    o.add_argument("--meshcat", action="store_true",
                   help="show the episode live in Meshcat, at real time (open the printed "
                        "URL in a browser)")
    o.add_argument("--keep-serving", action="store_true",
                   help="implies --meshcat: after the episode keep Meshcat serving, with the "
                        "episode's replay in its Animations panel, until Ctrl-C")
    o.add_argument("--record", metavar="FILE.html",
                   help="write a self-contained Meshcat HTML replay (open it in a browser; "
                        "no server needed; checked before the episode runs)")
    o.add_argument("--contact-window", nargs=2, type=float, metavar=("T0", "T1"),
                   help="also measure the simulated contact while the object slides "
                        "between T0 and T1 s: its tangential force over mu times its "
                        "normal force (1 = Coulomb's law), in the summary as "
                        "contact_friction_per_mu, and the same over the slides from rest "
                        "(their first 0.1 s) as contact_friction_per_mu_breakaway")
    run.set_defaults(func=cmd_run)

    sc = sub.add_parser("scenario", formatter_class=_Formatter,
                        help="show the effective scenario, list the presets",
                        description="Scenario files and presets.")
    sc.set_defaults(func=lambda args: _print_help(sc))
    which = sc.add_subparsers(dest="action", metavar="ACTION", parser_class=_ArgumentParser)
    show = which.add_parser(
        "show", formatter_class=_Formatter,
        help="print the effective scenario (file + --scenario-text + flags) as YAML",
        description="Prints the scenario `dart-drake run` would run with the same options, "
                    "every value explicit (a file that loads back to the same scenario).")
    _add_scenario_args(show, friendly=True)
    show.add_argument("--out", metavar="FILE", help="write it to FILE instead of stdout")
    show.set_defaults(func=cmd_scenario_show)
    lst = which.add_parser("list", help="the shipped presets and what each is for")
    lst.set_defaults(func=cmd_scenario_list)

    diagram = sub.add_parser("diagram", formatter_class=_Formatter,
                             help="write the closed loop's Graphviz diagram")
    diagram.add_argument("--method", default="pmpc", metavar="METHOD",
                         choices=(*METHODS, "none"),
                         help="the closed loop of this method, or 'none' for the station "
                              "alone (default: pmpc)")
    diagram.add_argument("--max-depth", type=int, default=1, metavar="N",
                         help="levels of nested diagrams opened (default: 1; 2 opens the "
                              "station)")
    diagram.add_argument("--out", required=True, metavar="FILE",
                         help="FILE.dot (Graphviz text; with Graphviz's `dot` installed also "
                              ".svg and .png beside it) or FILE.svg / .png / .pdf (rendered, "
                              "needs `dot`; the .dot beside it)")
    _add_scenario_args(diagram, friendly=True)
    diagram.set_defaults(func=cmd_diagram)

    plot = sub.add_parser("plot", formatter_class=_Formatter,
                          help="redraw a saved episode's error, tilt and path plots")
    plot.add_argument("episode", metavar="EPISODE.npz",
                      help="an episode log (`dart-drake run` writes DIR/episode.npz)")
    plot.add_argument("--out", metavar="DIR",
                      help="where to write the PNGs (default: the log's directory)")
    plot.set_defaults(func=cmd_plot)

    _add_bench(sub)

    pol = sub.add_parser("policy", formatter_class=_Formatter,
                         help="a policy file's recipe; how far two policies' actions differ",
                         description="LMPC policy files (`dart-drake train` writes them).")
    pol.set_defaults(func=lambda args: _print_help(pol))
    which = pol.add_subparsers(dest="action", metavar="ACTION", parser_class=_ArgumentParser)
    p = which.add_parser("show", formatter_class=_Formatter,
                         help="how the policy was made: command, commit, machine, versions")
    p.add_argument("policy", metavar="POLICY",
                   help="a policy file or package://dart_drake/... URL")
    p.set_defaults(func=cmd_policy_show)
    p = which.add_parser(
        "compare", formatter_class=_Formatter,
        help="whether two policies are the same: weights, and actions on random observations",
        description="Both actors act on the same random observations (uniform in "
                    "[-bound, bound] per entry, raw: each normalises its own way). Prints "
                    "weights_identical and the max and median over the observations of the "
                    "largest action difference: e.g. whether a rerun of a recipe gave the "
                    "shipped policy back.")
    p.add_argument("a", metavar="POLICY_A", help="a policy file or package:// URL")
    p.add_argument("b", metavar="POLICY_B", help="a policy file or package:// URL")
    p.add_argument("--samples", type=int, default=200, metavar="N",
                   help="random observations (default: 200)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="seed of the observations (default: 0)")
    p.add_argument("--bound", type=float, default=3.0, metavar="B",
                   help="observations uniform in [-B, B] per entry (default: 3)")
    p.set_defaults(func=cmd_policy_compare)

    tr = sub.add_parser("train", formatter_class=_Formatter,
                        help="train the LMPC adapter with stable-baselines3 PPO")
    _add_scenario_file_args(tr.add_argument_group(
        "scenario", "With --scenario-text the result goes to OUT/base_scenario.yaml, which "
                    "the training workers load."))
    tr.add_argument("--timesteps", type=int, metavar="N",
                    help="environment steps (default: 200000; --smoke: 256)")
    tr.add_argument("--workers", type=int, metavar="N",
                    help="parallel environments (default: 2; --smoke: 1)")
    tr.add_argument("--seed", type=int, metavar="N", help="training seed (default: 0)")
    tr.add_argument("--backend", choices=BACKENDS,
                    help="where the workers run: local processes or Ray actors, one CPU "
                         "each (default: local)")
    tr.add_argument("--ray-address", metavar="ADDR",
                    help="with --backend ray: join this Ray cluster (default: a local Ray "
                         "with --workers CPUs)")
    tr.add_argument("--max-minutes", type=float, metavar="MIN",
                    help="stop after this much wall time (a budget; default: none)")
    tr.add_argument("--episode-seconds", type=float, metavar="S",
                    help="simulated seconds per episode (default: 8; --smoke: 0.8)")
    tr.add_argument("--reward-w-psi", type=float, metavar="W",
                    help="reward cost of adapting, per logit unit of psi moved from nominal "
                         "(RewardConfig.w_psi; default 0)")
    tr.add_argument("--reward-w-fine", type=float, metavar="W",
                    help="weight of the reward's 5 mm-wide precision term around the goal "
                         "(RewardConfig.w_fine; default 0)")
    tr.add_argument("--reward-w-fit", type=float, metavar="W",
                    help="reward cost per m/s of the adapted model's one-step velocity "
                         "prediction error (RewardConfig.w_fit; default 0)")
    tr.add_argument("--teacher", choices=[t for t in TEACHERS if t],
                    help="start PPO from a behaviour clone of this teacher: identifier = "
                         "follow the friction identifier (needs ppo_adapter.identifier; "
                         "TrainConfig's docstring; default: PPO from scratch)")
    tr.add_argument("--bc-steps", type=int, metavar="N",
                    help="with --teacher: env steps of teacher rollouts to clone from "
                         "(default: 4096)")
    tr.add_argument("--learning-rate", type=float, metavar="LR",
                    help="PPO's learning rate (default: 3e-4)")
    tr.add_argument("--ent-coef", type=float, metavar="C",
                    help="PPO's entropy coefficient (default: 0.01)")
    tr.add_argument("--out", default="runs/train", metavar="DIR",
                    help="run directory: policy.pt, checkpoints, progress.csv, train.json "
                         "(default: runs/train)")
    tr.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    tr.add_argument("--smoke", action="store_true",
                    help="a tiny end-to-end run, about a minute (CI)")
    tr.set_defaults(func=cmd_train)

    sw = sub.add_parser("sweep", formatter_class=_Formatter,
                        help="the paper's evaluation: methods x configurations x goals, "
                             "resumable, then the report")
    sw.add_argument("--methods", metavar="A,B",
                    help=f"comma-separated, default {','.join(METHODS)}; {METHOD_HELP}")
    sw.add_argument("--protocol", choices=PROTOCOLS, metavar="PROTOCOL", help=PROTOCOL_HELP)
    sw.add_argument("--objects", metavar="A,B",
                    help="comma-separated, default cube,cylinder,sphere (the paper's sizes)")
    sw.add_argument("--masses", metavar="KG,KG", help="comma-separated kg, default "
                    f"{','.join(f'{m:g}' for m in MASSES)}")
    sw.add_argument("--frictions", metavar="MU,MU",
                    help=f"comma-separated, default {','.join(map(str, FRICTIONS))}")
    sw.add_argument("--goals", type=int, metavar="N",
                    help=f"goals per configuration, default {GOALS_PER_CONFIGURATION}")
    sw.add_argument("--radius", type=float, nargs=2, metavar=("MIN", "MAX"),
                    help="goal distance from the tray centre, m, default "
                         f"{GOAL_RADIUS[0]:g} {GOAL_RADIUS[1]:g}")
    sw.add_argument("--goal-angles", metavar="DEG,DEG",
                    help="comma-separated goal directions, deg from the tray's +x towards +y: "
                         "goal i at the i-th angle (a worst-case set; the radius as --radius "
                         "gives it), one goal per angle; default: uniform angles")
    sw.add_argument("--seed", type=int, metavar="N", help="goal seed, default 0")
    sw.add_argument("--duration", type=float, metavar="S",
                    help=f"simulated seconds per episode, default {EPISODE_SECONDS:g}")
    sw.add_argument("--station", choices=STATIONS, metavar="STATION",
                    help="dual_arm or gimbal, default dual_arm")
    sw.add_argument("--workers", type=int, metavar="N", help="parallel episodes, default 1")
    sw.add_argument("--out", metavar="DIR", help="sweep directory, default results/sweep")
    sw.add_argument("--backend", choices=BACKENDS, help="default local")
    sw.add_argument("--ray-address", metavar="ADDR",
                    help="join this Ray cluster (default: a local Ray)")
    sw.add_argument("--quick", action="store_true",
                    help="a few short gimbal episodes (explicit flags still apply)")
    _add_scenario_file_args(sw.add_argument_group(
        "scenario", "The base scenario of every episode (the grid sets object, goal and "
                    "seed); with --scenario-text the result goes to OUT/base_scenario.yaml, "
                    "which the workers load."), "the base scenario")
    sw.add_argument("--policy", metavar="FILE", help=POLICY_HELP)
    sw.add_argument("--max-episodes", type=int, metavar="N",
                    help="run at most this many of the missing episodes, then stop")
    sw.add_argument("--log-rate", type=float, metavar="HZ",
                    help="store each episode's log thinned to HZ (the signals the report "
                         "reads, ~13 kB per 20 s episode at 10 Hz): an archivable sweep; "
                         "default 0 = the full log")
    sw.set_defaults(func=cmd_sweep)

    rp = sub.add_parser("report", formatter_class=_Formatter,
                        help="rebuild a sweep's table and figures from its episode files")
    rp.add_argument("dir", metavar="DIR", help="the sweep directory")
    rp.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if the committed table.md or table.csv "
                         "differs from what the episode files give")
    rp.set_defaults(func=cmd_report)
    return parser


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a usage error (printed as one line).
        return e.code if isinstance(e.code, int) else 2
    except ConfigError as e:  # The default preset itself is broken.
        print(f"dart-drake: error: {e}", file=sys.stderr)
        return 2
    from dart_drake.systems.policy import PolicyError
    # What ran, as typed (`dart-drake train` records it with the policy).
    args.command_line = ["dart-drake", *(sys.argv[1:] if argv is None else argv)]
    try:
        return args.func(args)
    except (ConfigError, PolicyError) as e:
        # One line, whatever the message (a YAML parser's is several).
        message = " | ".join(line.strip() for line in str(e).splitlines() if line.strip())
        print(f"dart-drake: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM during a sweep: finished work is kept.
        # On a terminal a progress bar may hold the line.
        print(f"{chr(10) if sys.stderr.isatty() else ''}dart-drake: interrupted",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
