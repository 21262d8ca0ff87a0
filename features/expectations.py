"""Discounted feature expectations (Abbeel & Ng 2004, eq. 4), normalised by (1 - gamma)."""

from dataclasses import dataclass

import numpy as np

#: The standard error taken for a single episode: 0.5, the largest standard deviation of a quantity in
#: [0, 1] (Popoviciu's inequality), which every component of mu is. A sample of one has no spread to
#: measure; calling it 0 would let a loop read one demonstration as exact (and chase its noise).
SINGLE_EPISODE_STDERR = 0.5


@dataclass(frozen=True)
class FeatureExpectations:
    """A Monte-Carlo estimate of mu with its standard error.

    Attributes:
        mu: shape (k,); each component lies in [0, 1] when phi does.
        stderr: shape (k,); standard error of the mean over episodes. One episode says nothing of the
            spread: its stderr is ``SINGLE_EPISODE_STDERR``, the most a quantity in [0, 1] can have.
        episodes: number of episodes averaged.
    """

    mu: np.ndarray
    stderr: np.ndarray
    episodes: int

    @property
    def noise_floor(self) -> float:
        """Norm of the standard error: margins below this are indistinguishable from noise."""
        return float(np.linalg.norm(self.stderr))


def estimate_feature_expectations(phi: np.ndarray, gamma: float) -> FeatureExpectations:
    """Estimate mu = E[(1 - gamma) * sum_t gamma^t phi_t] from fixed-horizon episodes.

    Args:
        phi: shape (episodes, T, k); ``phi[:, t]`` is the feature of the state reached after action t.
        gamma: discount in (0, 1), the same one the apprentice optimises.

    Returns:
        The mean over episodes and its per-component standard error.
    """
    phi = np.asarray(phi, dtype=np.float64)
    if phi.ndim != 3 or phi.shape[0] < 1 or phi.shape[1] < 1:
        raise ValueError(f"phi must have shape (episodes >= 1, T >= 1, k), got {phi.shape}")
    if not np.all(np.isfinite(phi)):
        raise ValueError("phi contains NaN or infinite values")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must lie in (0, 1), got {gamma}")
    discounts = (1.0 - gamma) * gamma ** np.arange(phi.shape[1])
    per_episode = np.einsum("t,etk->ek", discounts, phi)
    episodes = per_episode.shape[0]
    if episodes > 1:
        stderr = per_episode.std(axis=0, ddof=1) / np.sqrt(episodes)
    else:
        stderr = np.full(phi.shape[2], SINGLE_EPISODE_STDERR)
    return FeatureExpectations(mu=per_episode.mean(axis=0), stderr=stderr, episodes=episodes)
