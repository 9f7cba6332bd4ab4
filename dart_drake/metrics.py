"""Episode metrics: the paper's definitions and conventional ones.

Signals are sampled on a uniform grid (the paper: 500 Hz for 20 s). With e_i = p_ref - p_i:

* steady-state error e_ss: mean of |e_i| over the last 20 % of the samples. (The paper
  writes |e_i|^2 but reports metres; we use |e_i| and say so.)
* settling time (paper): the time of the smallest index i_s with |e_i| <= eps for all
  i >= i_s, eps = 1.01 * e_ss. Measured from the first sample (t[0]).
* control effort: w_E sum |tau_i|^2 dt + w_R sum |(tau_i - tau_{i-1}) / dt|^2 over both arms'
  joint torques. The paper does not publish w_E, w_R; we fix w_E = 1e-2 and w_R = 1e-8
  (`EFFORT_WEIGHTS`), chosen once so the numbers are of the paper's order for a 20 s
  dual-arm episode, and never changed.
* conventional: settling into a 2 % band of the initial error, into a 5 mm band, overshoot
  (largest excursion past the goal along the initial error direction), success
  (final error <= 1 cm), final error.
* not in the paper: the steady command rate (`command_rate_rms`), the RMS of the tilt
  command's rate over the last 20 % of the samples (chatter at rest).
"""

import dataclasses as dc
import math

import numpy as np

EFFORT_WEIGHTS = (1e-2, 1e-8)  # (w_E, w_R), fixed for every reported number
SUCCESS_RADIUS = 0.01  # m


@dc.dataclass
class EpisodeMetrics:
    steady_state_error_m: float
    settling_time_s: float
    settling_time_2pct_s: float
    settling_time_5mm_s: float
    overshoot_m: float
    final_error_m: float
    control_effort: float
    success: bool
    steady_command_rate_rms: float = math.nan

    def as_dict(self) -> dict:
        return dc.asdict(self)


def _check_signal(t: np.ndarray, name: str, x: np.ndarray) -> None:
    if len(x) != len(t):
        raise ValueError(f"{name} has {len(x)} samples but t has {len(t)}")


def position_errors(p: np.ndarray, goal) -> np.ndarray:
    """|e_i| for positions p (n, 2) and a goal (2,)."""
    return np.linalg.norm(np.asarray(goal, dtype=float)[None, :] - np.asarray(p), axis=1)


def steady_state_error(err: np.ndarray, fraction: float = 0.2) -> float:
    """Mean |e| over the last `fraction` of the samples."""
    err = np.asarray(err, dtype=float)
    if err.size == 0:
        raise ValueError("no samples")
    n_last = max(1, int(round(fraction * len(err))))
    return float(np.mean(err[-n_last:]))


def settling_time(t: np.ndarray, err: np.ndarray, eps: float) -> float:
    """Time from t[0] of the first sample after which |e| <= eps for good (inf if never)."""
    err = np.asarray(err, dtype=float)
    outside = np.nonzero(err > eps)[0]
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    if last == len(err) - 1:
        return math.inf
    return float(t[last + 1] - t[0])


def control_effort(t: np.ndarray, tau: np.ndarray,
                   weights: tuple[float, float] = EFFORT_WEIGHTS) -> float:
    """w_E sum |tau_i|^2 dt + w_R sum |(tau_i - tau_{i-1})/dt|^2 on a uniform grid."""
    tau = np.asarray(tau, dtype=float)
    if len(tau) < 2:
        return 0.0
    dt = float(np.mean(np.diff(t)))
    w_E, w_R = weights
    energy = np.sum(tau**2) * dt
    rate = np.sum((np.diff(tau, axis=0) / dt) ** 2)
    return float(w_E * energy + w_R * rate)


def command_rate_rms(t: np.ndarray, u: np.ndarray, period: float,
                     fraction: float = 0.2) -> float:
    """RMS of |r_i| over the last `fraction` of the samples (e_ss's window), rad/s.

    r_i = (u_i - u_{i-m}) / (t_i - t_{i-m}), m = ceil(period / dt) >= 1 samples: the
    command's change over one MPC re-solve `period` T, roll and pitch in one norm. The MPC
    holds u between updates, so on a log with dt <= T (T a multiple of dt) r is each
    update's step |u_k - u_{k-1}| / T, held for T, and the figure does not depend on the
    log rate. A log coarser than T (a sweep's 10 Hz archive) gives the rate over its own
    sample period, which averages consecutive steps and reads lower for a chattering
    command: sweeps take it from the full log. nan if the window has no such pair.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"the command period must be finite and > 0 s, got {period!r}")
    n = len(t)
    if n < 2:
        return math.nan
    dt = float(np.median(np.diff(t)))
    m = max(1, math.ceil(period / dt - 1e-6))
    start = max(n - max(1, int(round(fraction * n))), m)
    if start >= n:
        return math.nan
    i = np.arange(start, n)
    rate = np.linalg.norm(u[i] - u[i - m], axis=1) / (t[i] - t[i - m])
    return float(np.sqrt(np.mean(rate**2)))


def overshoot(p: np.ndarray, goal, start) -> float:
    """Largest travel past the goal along the start->goal direction (m, >= 0)."""
    goal = np.asarray(goal, dtype=float)
    d = goal - np.asarray(start, dtype=float)
    norm = np.linalg.norm(d)
    if norm < 1e-12:
        return 0.0
    along = (np.asarray(p) - goal[None, :]) @ (d / norm)
    return float(max(0.0, along.max()))


def compute_metrics(t, p, goal, tau=None, u=None,
                    command_period: float | None = None) -> EpisodeMetrics:
    """All metrics of one episode.

    Args:
        t: sample times (n,), uniform.
        p: object positions p_TO (n, 2).
        goal: goal p_TO (2,).
        tau: joint torques (n, k) or None (effort reported as nan).
        u: tilt commands (n, 2), rad, or None (command rate reported as nan).
        command_period: the MPC's re-solve period, s (`command_rate_rms`); None: nan.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    _check_signal(t, "p", p)
    if not np.all(np.isfinite(p)):
        raise ValueError("p contains non-finite samples")
    err = position_errors(p, goal)
    e_ss = steady_state_error(err)
    e0 = err[0]
    effort = math.nan
    if tau is not None:
        tau = np.asarray(tau, dtype=float)
        _check_signal(t, "tau", tau)
        effort = control_effort(t, tau)
    rate = math.nan
    if u is not None and command_period is not None:
        u = np.asarray(u, dtype=float)
        _check_signal(t, "u", u)
        rate = command_rate_rms(t, u, command_period)
    return EpisodeMetrics(
        steady_state_error_m=e_ss,
        settling_time_s=settling_time(t, err, 1.01 * e_ss),
        settling_time_2pct_s=settling_time(t, err, 0.02 * e0) if e0 > 0 else 0.0,
        settling_time_5mm_s=settling_time(t, err, 0.005),
        overshoot_m=overshoot(p, goal, p[0]),
        final_error_m=float(err[-1]),
        control_effort=effort,
        success=bool(err[-1] <= SUCCESS_RADIUS),
        steady_command_rate_rms=rate,
    )
