"""Confidence intervals and the true-task summary of a policy's rollouts."""

import math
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
