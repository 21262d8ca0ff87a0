"""True-task summaries of a policy's rollouts, with confidence intervals."""

from typing import Any

import numpy as np

from irl.stats import mean_interval, wilson_interval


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
