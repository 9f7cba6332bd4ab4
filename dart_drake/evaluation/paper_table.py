"""The paper's own Table II numbers, for the comparison column of `dart-drake report`.

Transcribed by hand from the DART paper (``spec/dart_paper.tex``, Table II,
``\\label{tab:performance_metrics}``: "Performance comparison of different object geometries
with varying mass and friction parameters, each configuration averaged over 20 radially
sampled targets"; the LMPC settling / steady-state pairs are also listed in
``spec/REFERENCE.md``). The paper gives means only (no spread) and publishes no success rate;
its control effort uses weights it does not publish, so only its order of magnitude is
comparable with ours (`dart_drake.evaluation.metrics.EFFORT_WEIGHTS`). The LMPC control
effort of the sphere rows repeats the cube rows' digit for digit in the paper; it is
transcribed as printed.
"""

import dataclasses as dc

from dart_drake.names import METHODS


@dc.dataclass(frozen=True)
class PaperCell:
    """One (configuration, method) cell of Table II.

    Attributes:
        settling_time_s: settling time (s).
        steady_state_error_m: steady-state error (m).
        control_effort: control effort (the paper's unpublished weights).
    """

    settling_time_s: float
    steady_state_error_m: float
    control_effort: float


# (object, mass kg, friction) -> per metric, (PMPC, RMPC, LMPC), exactly as printed.
_ROWS = {
    ("cube", 1.0, 0.05): ((6.70, 17.14, 3.89), (0.060, 0.017, 0.0066),
                          (2174.35, 943.46, 2007.70)),
    ("cube", 1.0, 0.1): ((7.34, 16.92, 3.47), (0.020, 0.018, 0.0075),
                         (2131.62, 949.57, 1885.27)),
    ("cube", 1.0, 0.2): ((7.43, 17.02, 2.57), (0.020, 0.026, 0.016),
                         (2209.89, 1164.74, 1884.86)),
    ("cube", 2.0, 0.05): ((7.16, 21.11, 4.85), (0.050, 0.017, 0.0059),
                          (2328.56, 3873.42, 2085.31)),
    ("cube", 2.0, 0.1): ((6.52, 21.70, 4.91), (0.039, 0.013, 0.0055),
                         (2192.75, 3906.57, 2258.05)),
    ("cube", 2.0, 0.2): ((6.89, 21.30, 3.86), (0.039, 0.014, 0.0117),
                         (2275.39, 3941.35, 2182.49)),
    ("cylinder", 1.0, 0.05): ((6.24, 16.53, 4.02), (0.060, 0.025, 0.0030),
                              (1704.56, 992.04, 1780.91)),
    ("cylinder", 1.0, 0.1): ((5.92, 16.60, 4.22), (0.031, 0.021, 0.0026),
                             (1718.19, 893.93, 1782.94)),
    ("cylinder", 1.0, 0.2): ((4.97, 18.08, 4.74), (0.0019, 0.020, 0.0044),
                             (1172.72, 924.44, 2041.98)),
    ("cylinder", 2.0, 0.05): ((4.66, 15.82, 3.22), (0.0315, 0.013, 0.0044),
                              (1569.18, 2925.26, 2063.84)),
    ("cylinder", 2.0, 0.1): ((4.12, 19.48, 2.93), (0.0024, 0.014, 0.0044),
                             (1582.98, 2855.69, 1988.34)),
    ("cylinder", 2.0, 0.2): ((4.96, 18.61, 4.12), (0.040, 0.012, 0.0041),
                             (1659.26, 2970.69, 1926.88)),
    ("sphere", 1.0, 0.05): ((5.39, 15.58, 1.48), (0.0052, 0.034, 0.0166),
                            (1817.05, 1102.22, 2007.70)),
    ("sphere", 1.0, 0.1): ((4.27, 13.74, 1.21), (0.0047, 0.030, 0.0207),
                           (1651.87, 998.74, 1885.27)),
    ("sphere", 1.0, 0.2): ((4.30, 12.45, 1.39), (0.0060, 0.030, 0.0223),
                           (1735.35, 1164.49, 1884.86)),
    ("sphere", 2.0, 0.05): ((6.05, 11.97, 1.34), (0.054, 0.028, 0.0304),
                            (2068.16, 3461.95, 2085.31)),
    ("sphere", 2.0, 0.1): ((4.65, 10.83, 1.20), (0.0054, 0.031, 0.0301),
                           (2041.12, 3527.24, 2258.05)),
    ("sphere", 2.0, 0.2): ((5.76, 12.80, 0.82), (0.0137, 0.027, 0.0262),
                           (2107.73, 3515.69, 2182.49)),
}

TABLE_II = {
    (shape, mass, friction, method): PaperCell(settling[i], error[i], effort[i])
    for (shape, mass, friction), (settling, error, effort) in _ROWS.items()
    for i, method in enumerate(METHODS)
}


def paper_cell(shape: str, mass: float, friction: float, method: str) -> PaperCell | None:
    """The paper's Table II cell, or None for a configuration the paper did not run."""
    for (s, m, f, me), cell in TABLE_II.items():
        if s == shape and me == method and abs(m - mass) < 1e-9 and abs(f - friction) < 1e-9:
            return cell
    return None
