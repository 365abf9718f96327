"""How sure an evaluation is: 95 % intervals for its finish rate and its mean completion.

Twenty courses cannot tell 0.90 from 0.95; the interval says so beside the mean. The finish rate is
a share of independent courses, so its interval is Wilson's score interval, which stays inside
[0, 1] and is not degenerate at 0 or 20 of 20, where the normal approximation is. Mean completion
has no such form (completions pile up at 1 and at the places where courses fail), so its interval
is a percentile bootstrap over the courses, drawn from a fixed seed so that a table repeats.
"""

import math
from collections.abc import Sequence

import numpy as np

Z_95 = 1.959963984540054  # the standard normal's 97.5th percentile
RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson's score interval for a binomial share; (0, 1) with no trials, which says nothing."""
    if not 0 <= successes <= trials:
        raise ValueError(f"{successes} successes of {trials} trials")
    if trials == 0:
        return 0.0, 1.0
    share = successes / trials
    scale = 1 + z * z / trials
    centre = (share + z * z / (2 * trials)) / scale
    half = z * math.sqrt(share * (1 - share) / trials + z * z / (4 * trials * trials)) / scale
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_mean_interval(
    values: Sequence[float], resamples: int = RESAMPLES, seed: int = BOOTSTRAP_SEED, level: float = 0.95
) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean: the courses drawn with replacement `resamples`
    times, and the middle `level` of the means of the draws."""
    if not values:
        raise ValueError("no values to take the mean of")
    data = np.asarray(values, np.float64)
    draws = np.random.default_rng(seed).integers(0, len(data), (resamples, len(data)))
    means = data[draws].mean(axis=1)
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)
