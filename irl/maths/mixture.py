"""The mixture of policies closest to the expert in feature expectations (Abbeel & Ng 2004, sec. 3)."""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from irl.maths.checks import check_mus
from irl.maths.solver import solve


def mixture_weights(mu_expert: np.ndarray, mus: np.ndarray) -> np.ndarray:
    """Solve ``min_lam ||mu_E - lam @ mus||_2`` with lam on the probability simplex.

    Args:
        mu_expert: mu_E, shape (k,).
        mus: feature expectations of the candidate policies, shape (n, k).

    Returns:
        lam of shape (n,): non-negative, summing to 1. Executing policy j with probability lam[j]
        per episode has feature expectations lam @ mus.
    """
    mu_expert, mus = check_mus(mu_expert, mus)
    lam = cp.Variable(mus.shape[0], nonneg=True)
    problem = cp.Problem(cp.Minimize(cp.norm(mu_expert - mus.T @ lam, 2)), [cp.sum(lam) == 1])
    solve(problem, "mixture weights")
    # Interior-point solutions sit a hair off the simplex; snap them onto it.
    weights = np.clip(np.asarray(lam.value, dtype=np.float64), 0.0, None)
    return weights / weights.sum()


@dataclass(frozen=True)
class Mixture:
    """A mixture of policies: its weights, its feature expectations and how far they are from mu_E."""

    lam: np.ndarray  # (n,), on the simplex
    mu: np.ndarray  # (k,) = lam @ mus
    distance: float  # ||mu_E - mu||_2
    relative_distance: float  # distance / ||mu_E||_2


def fit_mixture(mu_expert: np.ndarray, mus: np.ndarray, uniform: bool = False) -> Mixture:
    """The closest mixture of ``mus`` (n, k) to mu_E (:func:`mixture_weights`), or their uniform one
    (MWAL's output)."""
    mu_expert, mus = check_mus(mu_expert, mus)
    if uniform:
        lam, mu = np.full(len(mus), 1.0 / len(mus)), mus.mean(axis=0)
    else:
        lam = mixture_weights(mu_expert, mus)
        mu = lam @ mus
    distance = float(np.linalg.norm(mu_expert - mu))
    return Mixture(lam, mu, distance, distance / float(np.linalg.norm(mu_expert)))
