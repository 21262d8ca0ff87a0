"""Confidence intervals, the true-task summary of a policy's rollouts, and statistics over seeds."""

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

Z95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default)."""
    if trials <= 0:
        raise ValueError("trials must be positive")
    p = successes / trials
    denom = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: np.ndarray, z: float = Z95) -> tuple[float, float, float]:
    """(mean, low, high): normal-approximation 95% interval of the mean."""
    values = np.asarray(values, dtype=np.float64)
    mean = float(values.mean())
    half = z * float(values.std(ddof=1)) / math.sqrt(values.size) if values.size > 1 else 0.0
    return mean, mean - half, mean + half


def normalised(score: float, random: float, expert: float) -> float | None:
    """Expert-normalised score (score - random) / (expert - random); None when expert equals random."""
    gap = expert - random
    return None if abs(gap) < 1e-12 else (score - random) / gap


def summarise_true_task(final_success: np.ndarray, returns: np.ndarray) -> dict[str, Any]:
    """Success rate with its Wilson 95% interval and mean true return with its 95% interval.

    Args:
        final_success: (E,) whether the arm was within the threshold at the end of each episode.
        returns: (E,) undiscounted true return of each episode.
    """
    successes, episodes = int(np.sum(final_success)), int(final_success.size)
    mean, low, high = mean_interval(returns)
    return {
        "success_rate": successes / episodes,
        "success_ci95": list(wilson_interval(successes, episodes)),
        "mean_return": mean,
        "return_ci95": [low, high],
        "episodes": episodes,
    }


def iqm(values: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% (Agarwal et al. 2021), ``trim_mean(x, 0.25)``."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(values, dtype=np.float64), 0.25))


def describe_over_seeds(values: Sequence[float], rng: np.random.Generator) -> dict[str, Any]:
    """Mean and IQM over seeds, each with a 95% percentile-bootstrap interval.

    The percentile method, not BCa: BCa's acceleration is undefined when every seed scores the same
    (success 1.0 everywhere is common here). With fewer than two seeds there is no interval (None).
    """
    from scipy.stats import bootstrap

    x = np.asarray(values, dtype=np.float64)
    entry: dict[str, Any] = {"n": int(x.size), "values": x.tolist()}
    for name, statistic in (("mean", np.mean), ("iqm", iqm)):
        entry[name] = float(statistic(x))
        if x.size < 2 or np.all(x == x[0]):
            entry[f"{name}_ci95"] = None if x.size < 2 else [float(x[0]), float(x[0])]
            continue
        result = bootstrap(
            (x,), statistic, method="percentile", confidence_level=0.95, n_resamples=2000, rng=rng
        )
        entry[f"{name}_ci95"] = [
            float(result.confidence_interval.low),
            float(result.confidence_interval.high),
        ]
    return entry
