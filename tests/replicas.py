"""Closed-loop outcomes checked on perturbed replicas of a scenario, not on one trajectory.

A closed-loop test that bounds an episode's error runs its scenario three times
(`run_replicas`) and checks the bound on all of them (`check_bound`), which names the worst
replica and its figure when one fails. The replicas are fixed, not drawn, so that a failure
names a scenario anyone can re-run (`REPLICAS`):

* 0: the scenario itself, unperturbed: the episode `dart-drake run` gives and the README
  quotes, so a converted test still checks everything the single-run test did;
* 1, 2: the object's initial position moved by (+0.5, -0.5) mm and (-0.5, +0.5) mm: a
  difference no outcome should depend on, which decorrelates the trajectory the way
  rounding-level differences (other BLAS kernels, another CPU) do.

Each `check_bound` also appends its figures to `RECORDS` (read by measurement scripts).
"""

import dataclasses as dc
import math
from collections.abc import Callable

from dart_drake.episode import EpisodeLog, episode_summary, run_episode
from dart_drake.scenario import Scenario


@dc.dataclass(frozen=True)
class Replica:
    """One perturbation of a scenario.

    Attributes:
        index: 0, 1, 2, ...
        initial_offset: added to ``scenario.object.initial_position`` (x, y), m.
    """

    index: int
    initial_offset: tuple[float, float] = (0.0, 0.0)

    def apply(self, scenario: Scenario) -> Scenario:
        """`scenario` itself for the unperturbed replica, else a copy with the object's
        initial position moved (the copy shares the other nested configs: do not mutate)."""
        if self.initial_offset == (0.0, 0.0):
            return scenario
        p = [a + b for a, b in zip(scenario.object.initial_position, self.initial_offset,
                                   strict=True)]
        return dc.replace(scenario, object=dc.replace(scenario.object, initial_position=p))

    def __str__(self) -> str:
        if self.initial_offset == (0.0, 0.0):
            return f"replica {self.index} (unperturbed)"
        dx, dy = (1e3 * v for v in self.initial_offset)
        return f"replica {self.index} (initial position {dx:+.1f}, {dy:+.1f} mm)"


REPLICAS = (Replica(0), Replica(1, (5e-4, -5e-4)), Replica(2, (-5e-4, 5e-4)))


@dc.dataclass
class ReplicaRun:
    """One replica's episode: the replica, its scenario, the log and `episode_summary`."""

    replica: Replica
    scenario: Scenario
    log: EpisodeLog
    summary: dict

    def __str__(self) -> str:
        status = self.log.status + (f": {self.log.reason}" if self.log.reason else "")
        return f"{self.replica} [{status}]"


def run_replicas(scenario: Scenario, method: str = "pmpc", replicas=REPLICAS,
                 **run_episode_args) -> list[ReplicaRun]:
    """Runs one episode of each replica of `scenario` with `run_episode`, one after the
    other (pydrake diagrams do not run in parallel threads)."""
    runs = []
    for replica in replicas:
        s = replica.apply(scenario)
        log = run_episode(s, method, **run_episode_args)
        runs.append(ReplicaRun(replica, s, log, episode_summary(log)))
    return runs


def ess(run: ReplicaRun) -> float:
    """Steady-state error (m); infinite for an episode that lost the object or failed."""
    if run.log.status != "ok":
        return math.inf
    return run.summary["steady_state_error_m"]


def final_error(run: ReplicaRun) -> float:
    """Final error (m); infinite for an episode that lost the object or failed."""
    if run.log.status != "ok":
        return math.inf
    return run.summary["final_error_m"]


# What every `check_bound` (figures, bound, worst replica) and `check_each` (failed
# replicas) call found, in call order; nothing here reads it.
RECORDS: list[dict] = []


def check_bound(runs, figure: Callable[[ReplicaRun], float], bound: float, what: str, *,
                strict: bool = False, scale: float = 1e3, unit: str = "mm") -> None:
    """Asserts ``figure(run) <= bound`` (``<`` if `strict`) on every replica run.

    On failure the message gives the worst (largest; NaN counts as worst) figure and its
    replica first, then every replica's figure and episode status. Figures are printed
    times `scale`, in `unit`.
    """
    __tracebackhide__ = True  # pytest: the failure points at the test, not here
    values = [float(figure(run)) for run in runs]
    worst = max(range(len(runs)),
                key=lambda i: math.inf if math.isnan(values[i]) else values[i])
    RECORDS.append({"what": what, "bound": bound, "strict": strict, "unit": unit,
                    "scale": scale, "worst_replica": runs[worst].replica.index,
                    "figures": values})
    holds = [v < bound if strict else v <= bound for v in values]  # NaN fails both
    if all(holds):
        return
    op = "<" if strict else "<="
    lines = [f"{what}: worst {scale * values[worst]:.3f} {unit} in {runs[worst]}, "
             f"bound {op} {scale * bound:.3f} {unit}; {sum(holds)} of {len(runs)} "
             f"replicas hold"]
    lines += [f"  {'ok  ' if h else 'FAIL'} {scale * v:.3f} {unit}  {run}"
              for run, v, h in zip(runs, values, holds, strict=True)]
    raise AssertionError("\n".join(lines))


def check_each(runs, check: Callable[[ReplicaRun], None]) -> None:
    """Runs `check(run)` (assertions) on every replica run and fails once, naming each
    replica whose check failed and why."""
    __tracebackhide__ = True
    failures, failed = [], []
    for run in runs:
        try:
            check(run)
        except AssertionError as error:
            failures.append(f"  {run}: {error}")
            failed.append(run.replica.index)
    RECORDS.append({"what": getattr(check, "__name__", "check"), "failed_replicas": failed,
                    "replicas": len(runs)})
    if failures:
        raise AssertionError(f"{len(failures)} of {len(runs)} replicas failed:\n"
                             + "\n".join(failures))
