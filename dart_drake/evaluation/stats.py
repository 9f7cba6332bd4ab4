"""Bootstrap intervals for the report and the model card (`scipy.stats.bootstrap`).

The intervals are percentile bootstraps with a fixed resampling seed, so that a rebuilt
report (`dart-drake report --check`) gives the same digits from the same episodes.
"""

import math

import numpy as np

#: Confidence level, resamples and seed of every interval the report prints.
CONFIDENCE = 0.95
RESAMPLES = 2000
SEED = 0


def bootstrap_interval(values, statistic=np.mean) -> tuple[float, float]:
    """The 95 % percentile-bootstrap interval of `statistic` (a numpy reduction taking
    ``axis``, e.g. np.mean or np.median) over `values` (finite floats).

    One value, or all equal, gives a zero-width interval at that value; none gives nan.
    """
    from scipy.stats import bootstrap
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan, math.nan
    if values.size == 1 or np.all(values == values[0]):
        v = float(statistic(values))
        return v, v
    result = bootstrap((values,), statistic, n_resamples=RESAMPLES, confidence_level=CONFIDENCE,
                       method="percentile", rng=np.random.default_rng(SEED), vectorized=True)
    return (float(result.confidence_interval.low), float(result.confidence_interval.high))
