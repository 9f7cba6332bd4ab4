"""The three shapes side by side: the same goal, PMPC on the gimbal station.

    .venv/bin/python examples/three_shapes.py [--station dual_arm] [--out results/three_shapes.png]

Prints each episode's outcome (success: within 1 cm of the goal at the end) and plots the
three paths on the tray in one figure.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dart_drake import ApplyScenarioText, LoadScenario, episode_summary, run_episode  # noqa: E402


def _mm(value) -> str:
    return "n/a" if value is None else f"{1000 * value:.1f} mm"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--station", default="gimbal", choices=("gimbal", "dual_arm"))
    parser.add_argument("--goal", type=float, nargs=2, default=[0.08, 0.06], metavar=("X", "Y"),
                        help="goal in the tray frame, m (default: 0.08 0.06)")
    parser.add_argument("--duration", type=float, default=6.0, help="simulated seconds")
    parser.add_argument("--out", default="results/three_shapes.png")
    args = parser.parse_args(argv)
    base = LoadScenario("default", scenario_text=(
        f"{{station: {args.station}, goal: [{args.goal[0]}, {args.goal[1]}], "
        f"duration: {args.duration}}}"))
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for shape, color in (("cube", "C2"), ("cylinder", "C4"), ("sphere", "C3")):
        # Changing the shape in an overlay gives the shape its own (the paper's) size.
        scenario = ApplyScenarioText(base, f"object: {{shape: {shape}}}")
        log = run_episode(scenario, "pmpc")
        summary = episode_summary(log)
        settling = summary["settling_time_s"]
        print(f"{shape:>8s}: {'success' if summary['success'] else 'no success'} "
              f"({summary['status']}), final error {_mm(summary['final_error_m'])}, "
              f"steady-state error {_mm(summary['steady_state_error_m'])}, settling "
              f"{'n/a' if settling is None else f'{settling:.2f} s'}")
        ax.plot(log.p_TO[:, 0], log.p_TO[:, 1], color=color, label=shape)
    ax.plot(*args.goal, "k*", ms=12, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x_T [m]")
    ax.set_ylabel("y_T [m]")
    ax.legend()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
