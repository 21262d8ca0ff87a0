"""The mixture of policies closest to the expert in feature expectations (Abbeel & Ng 2004, sec. 3), or of
those as close as mu_E's noise can tell, the one a recovered reward rates highest."""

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


def best_mixture_weights(mu_expert: np.ndarray, mus: np.ndarray, w: np.ndarray, radius: float) -> np.ndarray:
    """Of the mixtures within ``radius`` of mu_E, the one that ``w`` rates highest: ``max_lam w @ (lam @
    mus)`` s.t. ``||mu_E - lam @ mus||_2 <= radius``; the nearest mixture where none lies that close.

    mu_E is an estimate: mixtures closer to it than its noise all carry Abbeel & Ng's guarantee, and the
    nearest one can blend in a policy that reaches later or less, to match an expert slower than the
    quickest apprentice. Of those the reward recovered from the same loop picks.

    Args:
        mu_expert: mu_E, shape (k,).
        mus: feature expectations of the candidate policies, shape (n, k).
        w: the reward weights that rank them, shape (k,).
        radius: how far from mu_E a mixture may lie, >= 0.
    """
    mu_expert, mus = check_mus(mu_expert, mus)
    nearest = mixture_weights(mu_expert, mus)
    if radius <= float(np.linalg.norm(mu_expert - nearest @ mus)):
        return nearest  # no other mixture is as close
    lam = cp.Variable(mus.shape[0], nonneg=True)
    constraints = [cp.sum(lam) == 1, cp.norm(mu_expert - mus.T @ lam, 2) <= radius]
    solve(
        cp.Problem(cp.Maximize(np.asarray(w, dtype=np.float64) @ (mus.T @ lam)), constraints),
        "mixture weights",
    )
    weights = np.clip(np.asarray(lam.value, dtype=np.float64), 0.0, None)
    return weights / weights.sum()


@dataclass(frozen=True)
class Mixture:
    """A mixture of policies: its weights, its feature expectations and how far they are from mu_E."""

    lam: np.ndarray  # (n,), on the simplex
    mu: np.ndarray  # (k,) = lam @ mus
    distance: float  # ||mu_E - mu||_2
    relative_distance: float  # distance / ||mu_E||_2


def fit_mixture(
    mu_expert: np.ndarray,
    mus: np.ndarray,
    uniform: bool = False,
    prefer: tuple[np.ndarray, float] | None = None,
) -> Mixture:
    """The closest mixture of ``mus`` (n, k) to mu_E (:func:`mixture_weights`), their uniform one (MWAL's
    output), or with ``prefer = (w, radius)`` the best under w within radius of mu_E
    (:func:`best_mixture_weights`)."""
    mu_expert, mus = check_mus(mu_expert, mus)
    if uniform:
        lam, mu = np.full(len(mus), 1.0 / len(mus)), mus.mean(axis=0)
    else:
        lam = (
            mixture_weights(mu_expert, mus)
            if prefer is None
            else best_mixture_weights(mu_expert, mus, *prefer)
        )
        mu = lam @ mus
    distance = float(np.linalg.norm(mu_expert - mu))
    return Mixture(lam, mu, distance, distance / float(np.linalg.norm(mu_expert)))
