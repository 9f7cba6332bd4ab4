"""One PMPC episode on the dual-arm station, shown live in Meshcat.

    python examples/run_with_meshcat.py [--object sphere] [--goal 0.08 0.05]

Open the URL printed by Meshcat in a browser to watch the arms tilt the tray.
"""

import argparse

from pydrake.geometry import StartMeshcat

from dart_drake.closed_loop import episode_summary, run_episode
from dart_drake.scenario import LoadScenario


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="cube", choices=("cube", "cylinder", "sphere"))
    parser.add_argument("--goal", type=float, nargs=2, default=[0.1, 0.0])
    parser.add_argument("--duration", type=float, default=8.0)
    args = parser.parse_args()
    scenario = LoadScenario("default")
    scenario.object.shape = args.object
    scenario.object.size = 0.05 if args.object == "cube" else 0.025
    scenario.goal = args.goal
    scenario.duration = args.duration
    meshcat = StartMeshcat()
    log = run_episode(scenario, "pmpc", meshcat=meshcat)
    for key, value in episode_summary(log).items():
        print(f"{key:>24s}: {value}")
    input("Press Enter to exit (Meshcat closes with the process).")


if __name__ == "__main__":
    main()
