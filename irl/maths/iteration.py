"""One policy of the apprenticeship-learning loop, as the loop and the run's history files hold it.

Kept apart from the loop so that reading a history (the report) loads no solver.
"""

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Iteration:
    """Policy pi^(i) of the loop.

    Attributes:
        index: i; 0 is the uniformly random policy, i >= 1 the apprentices.
        w: shape (k,), the weights w^(i) pi^(i) was trained on; None for i = 0.
        t: the margin t^(i) computed when w^(i) was chosen; None for i = 0.
        mu: shape (k,), the estimated feature expectations of pi^(i).
        mu_stderr: shape (k,), their standard errors.
        metrics: what the training step reported (env steps, wall seconds, ...).
    """

    index: int
    w: np.ndarray | None
    t: float | None
    mu: np.ndarray
    mu_stderr: np.ndarray
    metrics: dict[str, Any] = field(default_factory=dict)


def mean_unit_weights(ws: np.ndarray) -> np.ndarray:
    """The mean of the unit rows of ``ws`` (n, k): a loop's recovered reward, keeping what each step added."""
    ws = np.asarray(ws, dtype=np.float64)
    return np.mean(ws / np.linalg.norm(ws, axis=1, keepdims=True), axis=0)
