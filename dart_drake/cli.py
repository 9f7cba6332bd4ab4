"""The ``dart-drake`` command line: run | diagram | bench.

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


def _write_json(path, data) -> None:
    if path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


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
    scenario = _load(args)
    if args.what == "station":
        result = benchmarks.bench_station(scenario, seconds=args.seconds)
    elif args.what == "mpc":
        result = benchmarks.bench_mpc(scenario, seconds=args.seconds, method=args.method)
    else:  # pragma: no cover - argparse restricts the choices
        raise ConfigError(f"unknown benchmark {args.what!r}")
    for key, value in result.items():
        print(f"{key:>28s}: {value:.4g}" if isinstance(value, float) else
              f"{key:>28s}: {value}")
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
    summary = run_and_report(scenario, method=args.method, out_dir=Path(args.out),
                             meshcat=args.meshcat, record=args.record,
                             policy=getattr(args, "policy", None))
    _write_json(args.json, summary)
    return 0 if summary["status"] == "ok" else 1


# ------------------------------------------------------------------------------ train
def cmd_train(args) -> int:
    import dataclasses as dc

    from dart_drake.rl.train import TrainConfig, smoke_config, train
    config = smoke_config() if args.smoke else TrainConfig()
    overrides = {k: v for k, v in (("timesteps", args.timesteps), ("workers", args.workers),
                                   ("seed", args.seed)) if v is not None}
    config = dc.replace(config, **overrides)
    if config.timesteps <= 0 or config.workers <= 0:
        raise ConfigError(f"--timesteps and --workers must be > 0, got {config.timesteps}, "
                          f"{config.workers}")
    summary = train(config, Path(args.out), scenario_file=args.scenario, resume=args.resume)
    print(f"trained {summary['timesteps']} steps in {summary['wall_time_s']:.1f} s; "
          f"policy: {summary['policy']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dart-drake", description=__doc__.splitlines()[0])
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
    tr.add_argument("--out", default="runs/train")
    tr.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    tr.add_argument("--smoke", action="store_true", help="a tiny end-to-end run (CI)")
    tr.set_defaults(func=cmd_train)

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bench.add_argument("what", choices=("station", "mpc"))
    _add_scenario_args(bench)
    bench.add_argument("--method", default="pmpc", choices=("pmpc", "rmpc", "lmpc"))
    bench.add_argument("--seconds", type=float, default=5.0, help="simulated seconds")
    bench.add_argument("--json", help="write the figures as JSON to this file")
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from dart_drake.rl.policy import PolicyError
    try:
        return args.func(args)
    except (ConfigError, PolicyError) as e:
        print(f"dart-drake: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
