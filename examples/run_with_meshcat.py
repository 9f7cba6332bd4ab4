"""One PMPC episode on the dual-arm station, shown live in Meshcat.

    python examples/run_with_meshcat.py [--object sphere] [--goal 0.08 0.05] [--duration 8]

Open the URL printed by Meshcat in a browser to watch the arms tilt the tray (the episode
runs at real time). ``--station gimbal`` shows the cheap gimbal station instead;
``--no-wait`` exits at the end instead of keeping Meshcat up until Enter (the script never
waits when its input is not a terminal, e.g. in CI).
"""

import argparse
import sys

from pydrake.geometry import StartMeshcat

from dart_drake.closed_loop import episode_summary, run_episode
from dart_drake.scenario import LoadScenario


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="cube", choices=("cube", "cylinder", "sphere"))
    parser.add_argument("--goal", type=float, nargs=2, default=[0.1, 0.0])
    parser.add_argument("--duration", type=float, default=8.0, help="simulated seconds")
    parser.add_argument("--station", default="dual_arm", choices=("dual_arm", "gimbal"))
    parser.add_argument("--no-wait", action="store_true",
                        help="exit at the end instead of waiting for Enter")
    args = parser.parse_args(argv)
    scenario = LoadScenario("default")
    scenario.station = args.station
    scenario.object.shape = args.object
    scenario.object.size = 0.05 if args.object == "cube" else 0.025
    scenario.goal = args.goal
    scenario.duration = args.duration
    scenario.validate()
    meshcat = StartMeshcat()
    log = run_episode(scenario, "pmpc", meshcat=meshcat)
    for key, value in episode_summary(log).items():
        print(f"{key:>24s}: {value}")
    if not args.no_wait and sys.stdin.isatty():
        input("Press Enter to exit (Meshcat closes with the process).")
    return 0 if log.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
