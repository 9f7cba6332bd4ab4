"""GoalSchedule: the goal p_TO* in force at each time (a single goal or a sequence)."""

import itertools

import numpy as np
from pydrake.systems.framework import LeafSystem


def goal_at(goal, goals, t: float) -> np.ndarray:
    """The goal in force at time `t`.

    Args:
        goal: the goal (x, y) before the first scheduled change, m.
        goals: the schedule: rows (t_i, x_i, y_i), t_i strictly increasing; goal i holds
            from t_i (inclusive) until t_{i+1}. Empty: `goal` for all t.
        t: time, s.
    """
    current = np.asarray(goal, dtype=float)
    for row in goals:
        if t >= row[0]:
            current = np.asarray(row[1:3], dtype=float)
        else:
            break
    return current.copy()


class GoalSchedule(LeafSystem):
    """A source of the goal in force at the context's time (a zero-order hold of the
    schedule).

    The value is a pure function of time, so the MPC (sampling at its period), the
    parameter adapter and the reward all see the same goal at the same instant.

    Input ports: none.
    Output port: ``goal`` (2: x, y m) = `goal_at(goal, goals, t)`.

    Args:
        goal: the goal before the first scheduled change, m.
        goals: rows (t, x, y) with t strictly increasing (validated by `Scenario`).
    """

    def __init__(self, goal, goals=()):
        super().__init__()
        self._goal = np.asarray(goal, dtype=float).reshape(2)
        self._goals = [tuple(float(v) for v in row) for row in goals]
        if any(len(row) != 3 for row in self._goals):
            raise ValueError(f"goals rows must be (t, x, y), got {list(goals)!r}")
        times = [row[0] for row in self._goals]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError(f"goals times must increase strictly, got {times!r}")
        self.DeclareVectorOutputPort("goal", 2, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def _calc(self, context, output):
        output.SetFromVector(goal_at(self._goal, self._goals, context.get_time()))
