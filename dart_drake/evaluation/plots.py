"""PNG plots of one episode: error vs time, tilt commands vs time, the path on the tray."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

TRAY_HALF = (0.20, 0.15)


def plot_episode(log, out_dir: Path) -> list:
    """Writes error.png, tilt.png and path.png into `out_dir`; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t, p, goal = log.t, log.p_TO, log.goal
    err = np.linalg.norm(p - goal[None, :], axis=1)
    title = f"{log.method.upper()} on {log.station} ({log.status})"
    paths = []

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, err * 1000)
    ax.axhline(5, color="0.6", ls="--", lw=0.8, label="5 mm")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|p_TO - goal| [mm]")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    paths.append(out_dir / "error.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, log.u[:, 0], label="roll command")
    ax.plot(t, log.u[:, 1], label="pitch command")
    ax.plot(t, log.tilt[:, 0], "--", lw=0.8, label="roll (tray)")
    ax.plot(t, log.tilt[:, 1], "--", lw=0.8, label="pitch (tray)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tilt [rad]")
    ax.set_title(title)
    ax.legend(ncol=2, fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "tilt.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.5, 4.4))
    ax.add_patch(Rectangle((-TRAY_HALF[0], -TRAY_HALF[1]), 2 * TRAY_HALF[0], 2 * TRAY_HALF[1],
                           fill=False, color="0.3"))
    ax.plot(p[:, 0], p[:, 1], lw=1.2, label="object")
    ax.plot(p[0, 0], p[0, 1], "o", color="C0", label="start")
    ax.plot(goal[0], goal[1], "*", ms=14, color="C3", label="goal")
    ax.set_aspect("equal")
    ax.set_xlim(-0.22, 0.22)
    ax.set_ylim(-0.17, 0.17)
    ax.set_xlabel("x_T [m]")
    ax.set_ylabel("y_T [m]")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    paths.append(out_dir / "path.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths
