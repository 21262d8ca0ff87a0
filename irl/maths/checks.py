"""Input validation shared by the IRL steps."""

import numpy as np


def check_mus(mu_expert: np.ndarray, mus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (mu_expert (k,), mus (n, k)) as float arrays, or raise ValueError naming the problem."""
    mu_expert = np.asarray(mu_expert, dtype=np.float64)
    mus = np.asarray(mus, dtype=np.float64)
    if mu_expert.ndim != 1 or mu_expert.size == 0:
        raise ValueError(f"mu_expert must be a non-empty vector, got shape {mu_expert.shape}")
    if mus.ndim != 2 or mus.shape[0] < 1 or mus.shape[1] != mu_expert.size:
        raise ValueError(
            f"mus must have shape (n >= 1, {mu_expert.size}) to match mu_expert, got {mus.shape}"
        )
    if not (np.all(np.isfinite(mu_expert)) and np.all(np.isfinite(mus))):
        raise ValueError("feature expectations contain NaN or infinite values")
    return mu_expert, mus
