"""PNG plots of one episode: error vs time, tilt vs time, the path on the tray.

Each title names the method, station, object (shape, size, mass, friction), goal and
outcome; the tray's outline and the area the object's centre can occupy come from the
episode's own scenario (``EpisodeLog.scenario_yaml``). `dart-drake plot EPISODE.npz`
redraws them from a saved log.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from dart_drake.evaluation.console import describe_object  # noqa: E402
from dart_drake.metrics import SUCCESS_RADIUS  # noqa: E402
from dart_drake.scenario import ConfigError  # noqa: E402

# Below this the error axis shows no detail worth a decade (mm).
_ERROR_FLOOR_MM = 1e-2
# The tilt plot stops this long after the last motion (s), when the rest is flat.
_TILT_TAIL_S = 1.0


def _scenario(log):
    """The episode's scenario, or None for a log whose scenario no longer loads."""
    from dart_drake.scenario import LoadScenario
    if not log.scenario_yaml:
        return None
    try:
        return LoadScenario(data=log.scenario_yaml)
    except ConfigError:
        return None


def _title(log, scenario) -> str:
    head = f"{log.method.upper()} on {log.station}"
    if scenario is None:
        return f"{head} ({log.status})"
    goal = np.asarray(log.goal, dtype=float)
    return (f"{head}: {describe_object(scenario.object)}\n"
            f"goal ({goal[0]:.3f}, {goal[1]:.3f}) m, {log.status}")


def active_until(t: np.ndarray, signals: np.ndarray, tolerance: float = 1e-3) -> float:
    """The last time any column of `signals` (n, k) is further than `tolerance` from its
    final value: after it, the plot would be a flat line."""
    if len(t) < 2:
        return float(t[-1]) if len(t) else 0.0
    away = np.any(np.abs(signals - signals[-1]) > tolerance, axis=1)
    moving = np.nonzero(away)[0]
    return float(t[moving[-1]]) if len(moving) else float(t[0])


def plot_episode(log, out_dir: Path) -> list:
    """Writes error.png, tilt.png and path.png into `out_dir`; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = _scenario(log)
    title = _title(log, scenario)
    t, p = log.t, log.p_TO_true
    goals = log.goal_per_sample
    paths = []

    # Error: a distance on a log axis (decades of approach, never a negative tick).
    err_mm = 1000 * np.linalg.norm(p - goals, axis=1)
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(t, np.maximum(err_mm, _ERROR_FLOOR_MM), color="C0", label="|p_TO - goal|")
    ax.axhline(1000 * SUCCESS_RADIUS, color="C2", ls=":", lw=0.9,
               label=f"success ({1000 * SUCCESS_RADIUS:g} mm)")
    ax.axhline(5, color="0.5", ls="--", lw=0.8, label="5 mm")
    ax.set_yscale("log")
    finite = err_mm[np.isfinite(err_mm)]
    if finite.size:
        low = 10 ** np.floor(np.log10(max(_ERROR_FLOOR_MM, finite.min())))
        ax.set_ylim(max(_ERROR_FLOOR_MM, low), 2 * max(finite.max(), 10.0))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance to goal [mm]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="major", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "error.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    # Tilt: command and measurement of one axis share a colour; the time axis ends soon
    # after the last motion instead of drawing the flat rest of the episode.
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for i, (name, color) in enumerate((("roll", "C0"), ("pitch", "C1"))):
        ax.plot(t, log.u[:, i], color=color, lw=1.2, label=f"{name} command")
        ax.plot(t, log.tilt[:, i], color=color, ls="--", lw=0.9, label=f"{name} (tray)")
    if len(t):
        motion = np.hstack([log.u, log.tilt]) if len(log.u) == len(t) else log.tilt
        end = active_until(t, motion) + _TILT_TAIL_S
        if end < 0.8 * t[-1]:
            ax.set_xlim(t[0], end)
            ax.text(0.99, 0.03, f"flat from {end - _TILT_TAIL_S:.1f} s to {t[-1]:.1f} s",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=8,
                    color="0.4")
    ax.axhline(0.0, color="0.7", lw=0.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tilt [rad]")
    ax.set_title(title, fontsize=9)
    ax.legend(ncol=2, fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "tilt.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    # Path: the tray, the area the object's centre can occupy, start and goal(s); the
    # legend beside the axes, off the tray.
    from dart_drake.scenario import Scenario, reachable_half_extents
    s = scenario if scenario is not None else Scenario()
    hx, hy = s.tray.half_extents()
    rx, ry = reachable_half_extents(s)
    fig, ax = plt.subplots(figsize=(7.2, 4.4))
    ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, fill=False, color="0.3",
                           label="tray"))
    ax.add_patch(Rectangle((-rx, -ry), 2 * rx, 2 * ry, fill=False, color="0.6", ls=":",
                           label="reachable (object centre)"))
    ax.plot(p[:, 0], p[:, 1], lw=1.2, color="C0", label="object")
    if len(p):
        ax.plot(p[0, 0], p[0, 1], "o", color="C0", label="start")
    distinct = [g for i, g in enumerate(goals) if i == 0 or np.any(g != goals[i - 1])]
    if not distinct:
        distinct = [np.asarray(log.goal, dtype=float)]
    for k, g in enumerate(distinct):
        ax.plot(g[0], g[1], "*", ms=14, color="C3", label="goal" if k == 0 else None)
        if len(distinct) > 1:
            ax.annotate(str(k + 1), (g[0], g[1]), textcoords="offset points",
                        xytext=(6, 6), fontsize=8, color="C3")
    ax.set_aspect("equal")
    ax.set_xlim(-1.1 * hx, 1.1 * hx)
    ax.set_ylim(-1.1 * hy, 1.1 * hy)
    ax.set_xlabel("x_T [m]")
    ax.set_ylabel("y_T [m]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    paths.append(out_dir / "path.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    plt.close(fig)
    return paths
