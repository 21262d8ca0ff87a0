"""The mixture of policies closest to the expert in feature expectations (Abbeel & Ng 2004, sec. 3)."""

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
