"""The console text of `dart-drake run`: the start line, a progress bar, the metrics.

The progress bar shows simulated time, the real-time factor and an ETA; on a terminal it
redraws one line, elsewhere (a log file, CI) it prints a line at each tenth of the
episode, so a long run is never silent. The metrics are printed with their units.
"""

import datetime
import math
import sys
import time


def _clock(seconds: float) -> str:
    return str(datetime.timedelta(seconds=round(seconds))) if math.isfinite(seconds) else "?"


class EpisodeProgress:
    """Call with the simulated time t (s) as the episode advances; `close` at the end."""

    def __init__(self, duration: float, label: str = "run", stream=None, width: int = 24):
        self.duration, self.label, self.width = float(duration), label, width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()
        self._next_line = 0.1  # fraction of the episode of the next non-terminal line
        self._last = 0.0
        self._printed = None  # the time of the last line printed (not on a terminal)

    def _text(self, t: float) -> str:
        fraction = min(1.0, t / self.duration) if self.duration > 0 else 1.0
        wall = time.perf_counter() - self.start
        rate = t / wall if wall > 0 else math.nan
        eta = (self.duration - t) / rate if rate and rate > 0 else math.inf
        filled = round(fraction * self.width)
        bar = "#" * filled + "-" * (self.width - filled)
        digits = 1 if self.duration >= 10 else 2
        return (f"{self.label}: [{bar}] {t:5.{digits}f}/{self.duration:.{digits}f} s simulated "
                f"({100 * fraction:3.0f} %), {rate:.2f}x real time, ETA {_clock(eta)}")

    def __call__(self, t: float) -> None:
        self._last = t
        if self.tty:
            self.stream.write("\r" + self._text(t))
            self.stream.flush()
        elif self.duration > 0 and t / self.duration >= self._next_line - 1e-9:
            self.stream.write(self._text(t) + "\n")
            self.stream.flush()
            self._printed = t
            while self._next_line <= t / self.duration + 1e-9:
                self._next_line += 0.1

    def close(self, t: float | None = None) -> None:
        """The final line (at `t`, default the last time seen), ending the bar."""
        t = self._last if t is None else t
        if self.tty:
            self.stream.write("\r" + self._text(t) + "\n")
        elif self._printed != t:
            self.stream.write(self._text(t) + "\n")
        self.stream.flush()


def describe_object(obj) -> str:
    """E.g. "cube 5.0 cm, 1 kg, mu 0.1"."""
    if obj.shape == "cube":
        size = f"{100 * obj.size:.1f} cm edge"
    elif obj.shape == "cylinder":
        size = f"r {100 * obj.size:.1f} cm x {100 * obj.length:.1f} cm"
    else:
        size = f"r {100 * obj.size:.1f} cm"
    return f"{obj.shape} ({size}, {obj.mass:g} kg, mu {obj.friction:g})"


def describe_run(scenario, method: str) -> str:
    """The line `dart-drake run` starts with: what runs, on what, towards which goal (and
    for LMPC, with which policy)."""
    goal = f"goal ({scenario.goal[0]:.3f}, {scenario.goal[1]:.3f}) m"
    if scenario.goals:
        goal += f" then {len(scenario.goals)} more"
    policy = f", policy {scenario.ppo_adapter.policy}" if method == "lmpc" else ""
    return (f"{method.upper()} on {scenario.station}: {describe_object(scenario.object)}, "
            f"{goal}, {scenario.duration:g} s simulated, seed {scenario.seed}{policy}")


# (summary key, unit, what None means) of the lines `dart-drake run` prints.
SUMMARY_LINES = (
    ("status", "", ""),
    ("success", "", ""),
    ("steady_state_error_m", "m", "no samples"),
    ("final_error_m", "m", "no samples"),
    ("settling_time_s", "s", "did not settle"),
    ("settling_time_5mm_s", "s", "never within 5 mm"),
    ("control_effort", "", "the gimbal station has no joint torques"),
    ("mpc_solve_ms_median", "ms", "no solves"),
    ("mpc_solve_ms_p99", "ms", "no solves"),
    ("realtime_factor", "x real time", ""),
    ("object_heading_deg", "deg", ""),
    ("contact_friction_per_mu", "", "the object did not slide in --contact-window"),
    ("contact_friction_per_mu_breakaway", "",
     "no slide in --contact-window began from rest within 0.1 s"),
)


def summary_lines(summary: dict) -> list[str]:
    """The metrics of `summary` (`episode_summary`) as aligned lines with units."""
    lines = []
    for key, unit, missing in SUMMARY_LINES:
        if key not in summary:
            continue
        value = summary[key]
        if value is None:
            text = f"n/a ({missing})" if missing else "n/a"
        elif isinstance(value, bool) or isinstance(value, str):
            text = str(value)
        elif unit == "m":
            text = f"{value:.4g} m ({1000 * value:.2f} mm)"
        elif key == "control_effort":
            text = (f"{value:.4g} (w_E sum |tau|^2 dt + w_R sum |dtau/dt|^2 over both arms, "
                    f"weights in dart_drake/metrics.py)")
        elif key == "contact_friction_per_mu":
            t0, t1 = summary["contact_window_s"]
            text = (f"{value:.3f} (the contact's tangential force over mu times its normal "
                    f"force, {summary['contact_sliding_samples']} sliding samples in "
                    f"{t0:g}-{t1:g} s; 1 = Coulomb's law)")
        elif key == "contact_friction_per_mu_breakaway":
            text = (f"{value:.3f} (the same over the {summary['contact_breakaway_samples']} "
                    f"of them within 0.1 s of the object's last rest: slides from stiction)")
        elif key == "object_heading_deg":
            text = f"{value:.1f} deg (the cylinder's axis from the tray's x, as the model has it)"
        else:
            text = f"{value:.4g} {unit}".rstrip()
        if key == "status" and summary.get("reason"):
            text += f" ({summary['reason']})"
        lines.append(f"{key:>22s}: {text}")
    return lines
