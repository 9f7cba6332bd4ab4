"""Fault injection: MPC solves that fail on purpose, reproducibly.

`FaultInjectingTrayTiltMpc` is a `TrayTiltMpc` whose update k (counted by the MPC's own
``num_solves`` status entry, so the pattern lives in the Context, not in Python state) has
its solve fail with probability ``failure_fraction``, decided by a generator seeded with
(seed, k): the same config gives the same failures in every episode. The failure goes
through the MPC's real failure path (fallback to the shifted previous plan, then the level
tray after ``max_consecutive_failures``), which is what the tests check.

Two kinds of fault:

* ``error``: the solver is not called and returns no usable iterate, as when Ipopt reports
  an error or a non-finite iterate: the next solve starts cold.
* ``timeout``: the solve runs, but is reported as stopped by its time limit (as a solve
  over ``ipopt_max_cpu_time`` is): the command is not used, the iterate warm-starts the
  next solve.

`MakeMpc(model, mpc_config, faults)` returns the plain `TrayTiltMpc` when no fault is
configured (``failure_fraction`` 0), so the nominal closed loop is untouched.
"""

import dataclasses as dc
import math

import numpy as np

from dart_drake.systems.mpc import MpcSolution, TrayTiltMpc, status_index

FAULT_MODES = ("error", "timeout")


@dc.dataclass
class MpcFaultConfig:
    """Injected MPC solver faults (`FaultInjectingTrayTiltMpc`).

    Attributes:
        failure_fraction: probability that an MPC update's solve fails, in [0, 1]; 0 turns
            fault injection off.
        mode: "error" (no usable iterate; the next solve starts cold) or "timeout" (the
            iterate is kept as the next warm start).
        seed: the failure of update k depends only on (seed, k).
        start_time: updates before this time (s) never fail.
        end_time: updates at or after this time (s) never fail; None means never.
    """

    failure_fraction: float = 0.0
    mode: str = "error"
    seed: int = 0
    start_time: float = 0.0
    end_time: float | None = None

    def enabled(self) -> bool:
        return self.failure_fraction > 0

    def validate(self, where: str = "faults") -> None:
        """Raises ValueError naming the offending field and its value."""
        if not (math.isfinite(self.failure_fraction) and 0 <= self.failure_fraction <= 1):
            raise ValueError(f"{where}.failure_fraction must be in [0, 1], got "
                             f"{self.failure_fraction!r}")
        if self.mode not in FAULT_MODES:
            raise ValueError(f"{where}.mode must be one of {FAULT_MODES}, got {self.mode!r}")
        if not math.isfinite(self.start_time):
            raise ValueError(f"{where}.start_time must be finite, got {self.start_time!r}")
        if self.end_time is not None and not math.isfinite(self.end_time):
            raise ValueError(f"{where}.end_time must be finite or None, got "
                             f"{self.end_time!r}")

    def fails(self, update_index: int, t: float) -> bool:
        """Whether update `update_index` (0-based), at time `t`, has its solve fail."""
        if not self.enabled() or t < self.start_time:
            return False
        if self.end_time is not None and t >= self.end_time:
            return False
        if self.failure_fraction >= 1:
            return True
        draw = np.random.default_rng([int(self.seed), int(update_index)]).random()
        return bool(draw < self.failure_fraction)


class FaultInjectingTrayTiltMpc(TrayTiltMpc):
    """A `TrayTiltMpc` whose solves fail as `MpcFaultConfig` says.

    Ports, state and failure handling are those of `TrayTiltMpc`; an injected failure is
    a failed solve there (status 1, then 2), with ``solver_status`` "injected fault: ...".

    Args:
        model: as for `TrayTiltMpc`.
        config: as for `TrayTiltMpc`.
        faults: which updates fail and how.
    """

    def __init__(self, model, config=None, faults: MpcFaultConfig | None = None):
        faults = dc.replace(faults) if faults is not None else MpcFaultConfig()
        faults.validate()
        self._faults = faults
        self._inject = False
        super().__init__(model, config)

    @property
    def faults(self) -> MpcFaultConfig:
        return dc.replace(self._faults)

    def _discrete_update(self, context, discrete_state):
        """`TrayTiltMpc`'s update, with this update's fault decided first."""
        # num_solves counts the updates so far: this one is update number num_solves.
        status = self.GetOutputPort("status").Eval(context)
        self._inject = self._faults.fails(int(status[status_index("num_solves")]),
                                          context.get_time())
        try:
            return super()._discrete_update(context, discrete_state)
        finally:
            self._inject = False

    def solve(self, X0, goal, params=None, u_prev=None, initial_guess=None,
              **kwargs) -> MpcSolution:
        """`TrayTiltMpc.solve`, failing as configured when called from a faulty update."""
        if not self._inject:
            return super().solve(X0, goal, params, u_prev, initial_guess, **kwargs)
        if self._faults.mode == "timeout":
            solution = super().solve(X0, goal, params, u_prev, initial_guess, **kwargs)
            # The iterate warm-starts the next solve only if it is usable, as after a real
            # time limit.
            usable = solution.success or solution.stopped_by_limit
            return dc.replace(solution, success=False, cost=math.nan, stopped_by_limit=usable,
                              solver_status="injected fault: time limit")
        n = self.num_decision_variables()
        N = self.horizon
        return MpcSolution(False, "injected fault: solver error",
                           np.full((N + 1, 8), math.nan), np.full((N, 2), math.nan),
                           np.full(n, math.nan), math.nan, 0.0)


def MakeMpc(model, mpc_config=None, faults: MpcFaultConfig | None = None) -> TrayTiltMpc:
    """The closed loop's MPC: `TrayTiltMpc`, or `FaultInjectingTrayTiltMpc` when `faults`
    injects any."""
    if faults is not None and faults.enabled():
        return FaultInjectingTrayTiltMpc(model, mpc_config, faults)
    return TrayTiltMpc(model, mpc_config)
