"""The paper's own Table II numbers, for the comparison column of `dart-drake report`.

They are project data, ``assets/paper/table_ii.csv``: one row per (object, mass,
friction, method) with the settling time (s), steady-state error (m) and control effort,
as printed in the DART paper's Table II ("each configuration averaged over 20 radially
sampled targets"); `tests/test_report.py` checks every number against the table's LaTeX
source. The paper gives means only (no spread) and publishes no success rate; its control
effort uses weights it does not publish, so only its order of magnitude is comparable with
ours (`dart_drake.metrics.EFFORT_WEIGHTS`). The LMPC control effort of the sphere rows
repeats the cube rows' digit for digit in the paper; it is transcribed as printed.
"""

import csv
import dataclasses as dc

from dart_drake.parser import assets_dir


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


def table_ii_path():
    """The shipped Table II, ``assets/paper/table_ii.csv``."""
    return assets_dir() / "paper" / "table_ii.csv"


def _load() -> dict:
    with open(table_ii_path(), newline="") as f:
        return {(row["object"], float(row["mass_kg"]), float(row["friction"]), row["method"]):
                PaperCell(float(row["settling_time_s"]), float(row["steady_state_error_m"]),
                          float(row["control_effort"]))
                for row in csv.DictReader(f)}


#: (object, mass kg, friction, method) -> PaperCell, for the paper's 18 configurations.
TABLE_II = _load()


def paper_cell(shape: str, mass: float, friction: float, method: str) -> PaperCell | None:
    """The paper's Table II cell, or None for a configuration the paper did not run."""
    for (s, m, f, me), cell in TABLE_II.items():
        if s == shape and me == method and abs(m - mass) < 1e-9 and abs(f - friction) < 1e-9:
            return cell
    return None
