"""One PMPC episode on the dual-arm station, shown live in Meshcat.

    .venv/bin/python examples/run_with_meshcat.py [--object sphere] [--goal 0.08 0.05]

Open the URL it prints in a browser to watch the arms tilt the tray (the episode runs at
real time). ``--station gimbal`` shows the cheap gimbal station instead; ``--no-wait``
exits at the end instead of keeping Meshcat up until Enter (the script never waits when
its input is not a terminal, e.g. in CI). `dart-drake run --meshcat --keep-serving` does
the same from the command line, with a goal marker and the episode's replay.
"""

import argparse
import sys

import numpy as np
from pydrake.geometry import StartMeshcat

from dart_drake import LoadScenario, episode_summary, run_episode
from dart_drake.evaluation.console import summary_lines
from dart_drake.evaluation.viewer import CAMERA_POSES
from dart_drake.names import SHAPES, STATIONS


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="cube", choices=SHAPES)
    parser.add_argument("--goal", type=float, nargs=2, default=[0.1, 0.0], metavar=("X", "Y"),
                        help="goal in the tray frame, m (default: 0.1 0)")
    parser.add_argument("--duration", type=float, default=8.0, help="simulated seconds")
    parser.add_argument("--station", default="dual_arm", choices=STATIONS)
    parser.add_argument("--no-wait", action="store_true",
                        help="exit at the end instead of waiting for Enter")
    args = parser.parse_args(argv)
    # The default preset with an overlay: a new shape gets its own size.
    scenario = LoadScenario("default", scenario_text=(
        f"{{station: {args.station}, object: {{shape: {args.object}}}, "
        f"goal: [{args.goal[0]}, {args.goal[1]}], duration: {args.duration}}}"))
    meshcat = StartMeshcat()
    camera, target = CAMERA_POSES[scenario.station]
    meshcat.SetCameraPose(np.array(camera), np.array(target))
    print(f"Meshcat: {meshcat.web_url()}")
    log = run_episode(scenario, "pmpc", meshcat=meshcat)
    print("\n".join(summary_lines(episode_summary(log))))
    if not args.no_wait and sys.stdin.isatty():
        input("Press Enter to exit (Meshcat closes with the process).")
    return 0 if log.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
