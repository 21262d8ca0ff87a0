"""Projection step of Abbeel & Ng (2004), section 3.1: no solver needed."""

import numpy as np

from irl.maths.checks import check_mus


def projected_mu_bar(mu_expert: np.ndarray, mus: np.ndarray) -> np.ndarray:
    """mu_bar^(i-1) by the paper's recursion over the rows of ``mus`` (mu^(0), ..., mu^(i-1)).

    mu_bar^(0) = mu^(0); each later mu^(j) moves mu_bar to the orthogonal projection of mu_E onto the
    line through mu_bar and mu^(j). A row equal to mu_bar leaves it unchanged.
    """
    mu_expert, mus = check_mus(mu_expert, mus)
    mu_bar = mus[0].copy()
    for mu in mus[1:]:
        step = mu - mu_bar
        norm_sq = float(step @ step)
        if norm_sq > 0.0:
            mu_bar = mu_bar + (step @ (mu_expert - mu_bar)) / norm_sq * step
    return mu_bar


def projection_weights(mu_expert: np.ndarray, mus: np.ndarray) -> tuple[np.ndarray, float]:
    """The projection method's w^(i) = mu_E - mu_bar^(i-1) and t^(i) = ||w^(i)||_2.

    Args:
        mu_expert: mu_E, shape (k,).
        mus: mu^(0) (the random policy's) to mu^(i-1), in order, shape (i, k).
    """
    mu_expert, _ = check_mus(mu_expert, mus)
    w = mu_expert - projected_mu_bar(mu_expert, mus)
    return w, float(np.linalg.norm(w))
