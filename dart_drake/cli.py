"""The ``dart-drake`` command line: run | diagram | bench | train | sweep | report.

Every bad input (unknown object, mass <= 0, goal off the tray, broken YAML, ...) prints one
line naming the bad value and exits with status 2.
"""

import argparse
import json
import sys
from pathlib import Path

from dart_drake.objects import ConfigError


def _add_scenario_args(p: argparse.ArgumentParser, *, station_default=None) -> None:
    p.add_argument("--scenario", default="default",
                   help="scenario YAML file or preset name (default, paper)")
    p.add_argument("--station", choices=("dual_arm", "gimbal"), default=station_default,
                   help="override the scenario's station")


def _load(args):
    from dart_drake.scenario import LoadScenario
    scenario = LoadScenario(args.scenario)
    if getattr(args, "station", None):
        scenario.station = args.station
    return scenario


class _ArgumentParser(argparse.ArgumentParser):
    """argparse with the CLI's error convention: one line on stderr, exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _check_writable(path, what="--json") -> None:
    """Raises ConfigError unless a file can be written at `path` (checked before long runs)."""
    if not path:
        return
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = path.parent / f".{path.name}.write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise ConfigError(f"{what} file {str(path)!r} is not writable: {e}") from e


def _write_json(path, data) -> None:
    if path:
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        except OSError as e:
            raise ConfigError(f"--json file {str(path)!r} is not writable: {e}") from e


# ------------------------------------------------------------------------------ diagram
def cmd_diagram(args) -> int:
    from dart_drake.evaluation.inspection import write_diagram
    scenario = _load(args)
    files = write_diagram(scenario, Path(args.out), method=args.method,
                          max_depth=args.max_depth)
    for f in files:
        print(f"wrote {f}")
    return 0


# ------------------------------------------------------------------------------ bench
def cmd_bench(args) -> int:
    from dart_drake.evaluation import benchmarks
    _check_writable(args.json)
    if args.what == "robustness":
        return cmd_bench_robustness(args)
    scenario = _load(args)
    if args.what == "station":
        result = benchmarks.bench_station(scenario, seconds=args.seconds)
    elif args.what == "mpc":
        result = benchmarks.bench_mpc(scenario, seconds=args.seconds, method=args.method)
    elif args.what == "train":
        from dart_drake.rl.train import bench_train
        result = bench_train(args.scenario or "default", seconds=args.seconds,
                             policy=args.policy)
    elif args.what == "sweep":
        from dart_drake.evaluation.sweep import bench_sweep
        result = bench_sweep(scenario, seconds=args.seconds, episodes=args.episodes)
    else:  # pragma: no cover - argparse restricts the choices
        raise ConfigError(f"unknown benchmark {args.what!r}")
    for key, value in result.items():
        print(f"{key:>28s}: {value:.4g}" if isinstance(value, float) else
              f"{key:>28s}: {value}")
    _write_json(args.json, result)
    return 0


def cmd_bench_robustness(args) -> int:
    from dart_drake.evaluation.robustness import (
        CONDITIONS,
        RobustnessDurations,
        format_table,
        run_robustness,
    )
    scenario = _load(args)
    if not args.station:
        scenario.station = "gimbal"  # The cheap station unless asked (the suite is long).
    durations = RobustnessDurations.quick() if args.quick else RobustnessDurations()
    for name, value in (("single", args.duration), ("sequence", args.sequence_duration)):
        if value is not None:
            setattr(durations, name, value)
    conditions = args.conditions.split(",") if args.conditions else None
    for c in conditions or ():
        if c not in CONDITIONS:
            raise ConfigError(f"--conditions: {c!r} is not one of {', '.join(CONDITIONS)}")
    result = run_robustness(scenario, methods=args.methods, conditions=conditions,
                            durations=durations, policy=args.policy,
                            progress=lambda text: print(f"running {text}", file=sys.stderr))
    result["quick"] = bool(args.quick)
    result["table"] = format_table(result)
    print(result["table"])
    _write_json(args.json, result)
    return 0


# ------------------------------------------------------------------------------ run
def cmd_run(args) -> int:
    from dart_drake.closed_loop import run_and_report
    scenario = _load(args)
    if args.object:
        scenario.object.shape = args.object
        if args.object == "cylinder":
            scenario.object.size, scenario.object.length = 0.025, 0.05
        elif args.object == "sphere":
            scenario.object.size = 0.025
        else:
            scenario.object.size = 0.05
    if args.mass is not None:
        scenario.object.mass = args.mass
    if args.friction is not None:
        scenario.object.friction = args.friction
    if args.goal is not None:
        scenario.goal = list(args.goal)
    if args.duration is not None:
        scenario.duration = args.duration
    if args.seed is not None:
        scenario.seed = args.seed
    scenario.validate()
    _check_writable(args.json)
    summary = run_and_report(scenario, method=args.method, out_dir=Path(args.out),
                             meshcat=args.meshcat, record=args.record,
                             policy=getattr(args, "policy", None))
    _write_json(args.json, summary)
    return 0 if summary["status"] == "ok" else 1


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
    from dart_drake.evaluation.sweep import SweepConfig, run_sweep
    config = SweepConfig.create(
        quick=args.quick, methods=_list_arg("--methods", args.methods),
        objects=_list_arg("--objects", args.objects),
        masses=_list_arg("--masses", args.masses, float),
        frictions=_list_arg("--frictions", args.frictions, float), goals=args.goals,
        radius=list(args.radius) if args.radius else None, seed=args.seed,
        duration=args.duration, station=args.station, workers=args.workers, out=args.out,
        backend=args.backend, ray_address=args.ray_address, scenario=args.scenario,
        policy=args.policy, max_episodes=args.max_episodes, log_rate_hz=args.log_rate)
    result = run_sweep(config)
    print(f"{len(result.ran)} episodes run ({len(result.errors)} errors), "
          f"{len(result.skipped)} already done, of {len(result.planned)}; "
          f"{result.wall_time_s:.1f} s")
    for f in result.report_files:
        print(f"wrote {f}")
    return 0


def cmd_report(args) -> int:
    from dart_drake.evaluation.report import build_report
    for f in build_report(Path(args.dir)):
        print(f"wrote {f}")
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
                                   ("reward_w_fit", args.reward_w_fit))
                 if v is not None}
    config = dc.replace(config, **overrides)
    if config.timesteps <= 0 or config.workers <= 0:
        raise ConfigError(f"--timesteps and --workers must be > 0, got {config.timesteps}, "
                          f"{config.workers}")
    summary = train(config, Path(args.out), scenario_file=args.scenario, resume=args.resume)
    print(f"trained {summary['timesteps']} steps in {summary['wall_time_s']:.1f} s; "
          f"policy: {summary['policy']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(prog="dart-drake", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="one closed-loop episode: metrics and plots")
    _add_scenario_args(run)
    run.add_argument("--method", default="pmpc", choices=("pmpc", "rmpc", "lmpc"))
    run.add_argument("--object", choices=("cube", "cylinder", "sphere"))
    run.add_argument("--mass", type=float)
    run.add_argument("--friction", type=float)
    run.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"))
    run.add_argument("--duration", type=float)
    run.add_argument("--seed", type=int)
    run.add_argument("--policy", help="LMPC policy file (default: the shipped policy)")
    run.add_argument("--out", default="results/run", help="output directory for plots")
    run.add_argument("--json", help="write the summary as JSON to this file")
    run.add_argument("--meshcat", action="store_true", help="visualize in Meshcat")
    run.add_argument("--record", help="write a self-contained Meshcat HTML replay")
    run.set_defaults(func=cmd_run)

    diagram = sub.add_parser("diagram", help="write the closed loop's Graphviz diagram")
    _add_scenario_args(diagram)
    diagram.add_argument("--method", default="pmpc", choices=("pmpc", "rmpc", "lmpc", "none"),
                         help="'none' draws the station alone")
    diagram.add_argument("--max-depth", type=int, default=1)
    diagram.add_argument("--out", required=True, help="output .dot file")
    diagram.set_defaults(func=cmd_diagram)

    tr = sub.add_parser("train", help="train the LMPC adapter with stable-baselines3 PPO")
    tr.add_argument("--scenario", default="default")
    tr.add_argument("--timesteps", type=int)
    tr.add_argument("--workers", type=int)
    tr.add_argument("--seed", type=int)
    tr.add_argument("--max-minutes", type=float,
                    help="stop after this much wall time (a budget; default: none)")
    tr.add_argument("--episode-seconds", type=float, help="simulated seconds per episode")
    tr.add_argument("--reward-w-psi", type=float,
                    help="reward cost of adapting, per logit unit of psi moved from nominal "
                         "(RewardConfig.w_psi; default 0)")
    tr.add_argument("--reward-w-fine", type=float,
                    help="weight of the reward's 5 mm-wide precision term around the goal "
                         "(RewardConfig.w_fine; default 0)")
    tr.add_argument("--reward-w-fit", type=float,
                    help="reward cost per m/s of the adapted model's one-step velocity "
                         "prediction error (RewardConfig.w_fit; default 0)")
    tr.add_argument("--out", default="runs/train")
    tr.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    tr.add_argument("--smoke", action="store_true", help="a tiny end-to-end run (CI)")
    tr.set_defaults(func=cmd_train)

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bench.add_argument("what", choices=("station", "mpc", "sweep", "robustness", "train"))
    _add_scenario_args(bench)
    bench.add_argument("--method", default="pmpc", choices=("pmpc", "rmpc", "lmpc"))
    bench.add_argument("--seconds", type=float, default=5.0, help="simulated seconds")
    bench.add_argument("--json", help="write the figures as JSON to this file")
    bench.add_argument("--episodes", type=int, default=4,
                       help="sweep: episodes per worker count")
    bench.add_argument("--methods", nargs="+", choices=("pmpc", "rmpc", "lmpc"),
                       help="robustness: the methods (default all; lmpc n/a without a policy)")
    bench.add_argument("--conditions", help="robustness: comma-separated conditions "
                                            "(default all; long_run only on dual_arm)")
    bench.add_argument("--duration", type=float,
                       help="robustness: single-goal episode length, s (default 10; quick 2)")
    bench.add_argument("--sequence-duration", type=float,
                       help="robustness: goal-sequence episode length, s (default 60)")
    bench.add_argument("--quick", action="store_true",
                       help="robustness: short episodes (a smoke run, not a measurement)")
    bench.add_argument("--policy", help="robustness, train: LMPC policy file")
    bench.set_defaults(func=cmd_bench)

    sw = sub.add_parser("sweep", help="the paper's evaluation: methods x configurations x "
                                      "goals, resumable, then the report")
    sw.add_argument("--methods", help="comma-separated, default pmpc,rmpc,lmpc")
    sw.add_argument("--objects", help="comma-separated, default cube,cylinder,sphere")
    sw.add_argument("--masses", help="comma-separated kg, default 1,2")
    sw.add_argument("--frictions", help="comma-separated, default 0.05,0.1,0.2")
    sw.add_argument("--goals", type=int, help="goals per configuration, default 20")
    sw.add_argument("--radius", type=float, nargs=2, metavar=("MIN", "MAX"),
                    help="goal radius range (m), default 0.08 0.12")
    sw.add_argument("--seed", type=int, help="goal seed, default 0")
    sw.add_argument("--duration", type=float, help="seconds per episode, default 20")
    sw.add_argument("--station", choices=("dual_arm", "gimbal"), help="default dual_arm")
    sw.add_argument("--workers", type=int, help="parallel episodes, default 1")
    sw.add_argument("--out", help="sweep directory, default results/sweep")
    sw.add_argument("--backend", choices=("local", "ray"), help="default local")
    sw.add_argument("--ray-address", help="join this Ray cluster (default: a local Ray)")
    sw.add_argument("--quick", action="store_true",
                    help="a few short gimbal episodes (explicit flags still apply)")
    sw.add_argument("--scenario", help="base scenario YAML file or preset, default default")
    sw.add_argument("--policy", help="LMPC policy file (default: the shipped policy)")
    sw.add_argument("--max-episodes", type=int,
                    help="run at most this many of the missing episodes, then stop")
    sw.add_argument("--log-rate", type=float, metavar="HZ",
                    help="store each episode's log thinned to HZ (the signals the report "
                         "reads, ~13 kB per 20 s episode at 10 Hz): an archivable sweep; "
                         "default 0 = the full log")
    sw.set_defaults(func=cmd_sweep)

    rp = sub.add_parser("report", help="rebuild a sweep's table and figures from its "
                                       "episode files")
    rp.add_argument("dir", help="the sweep directory")
    rp.set_defaults(func=cmd_report)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, or a usage error (already printed as one line).
        return e.code if isinstance(e.code, int) else 2
    from dart_drake.rl.policy import PolicyError
    try:
        return args.func(args)
    except (ConfigError, PolicyError) as e:
        # One line, whatever the message (a YAML parser's is several).
        message = " | ".join(line.strip() for line in str(e).splitlines() if line.strip())
        print(f"dart-drake: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM during a sweep: finished work is kept.
        print("dart-drake: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
