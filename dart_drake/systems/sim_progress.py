"""A system that reports simulation progress: a callback of the simulated time."""

from collections.abc import Callable

from pydrake.systems.framework import LeafSystem


class SimulationProgress(LeafSystem):
    """Calls ``callback(t)`` from a periodic publish event every `period` seconds of
    simulated time (and at t = 0): what a progress bar or a live viewer hook needs.

    No ports and no state: added beside a closed loop (in an enclosing diagram), it
    changes nothing the loop computes. Choose `period` as a multiple of the loop's
    discrete period so that its events fall on the loop's own sample times.
    """

    def __init__(self, period: float, callback: Callable[[float], None]):
        super().__init__()
        if not period > 0:
            raise ValueError(f"SimulationProgress period must be > 0 s, got {period!r}")
        self._callback = callback
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0,
                                         publish=self._publish)

    def _publish(self, context):
        self._callback(context.get_time())
