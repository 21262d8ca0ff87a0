"""Max-margin step of Abbeel & Ng (2004), section 3."""

import cvxpy as cp
import numpy as np

from irl.maths.checks import check_mus
from irl.maths.solver import solve


def max_margin_weights(mu_expert: np.ndarray, mus: np.ndarray) -> tuple[np.ndarray, float]:
    """Solve ``max_{t, w} t  s.t.  w.mu_E >= w.mu_j + t for every j,  ||w||_2 <= 1``.

    Args:
        mu_expert: mu_E, shape (k,).
        mus: feature expectations of the policies found so far, shape (n, k).

    Returns:
        (w, t): w of shape (k,) and the margin t. When mu_E lies outside the convex hull of ``mus``,
        t is its distance to the hull and w the unit direction from the hull towards mu_E; inside, t = 0.
    """
    mu_expert, mus = check_mus(mu_expert, mus)
    w = cp.Variable(mu_expert.size)
    t = cp.Variable()
    constraints = [(mus - mu_expert) @ w + t <= 0, cp.norm(w, 2) <= 1]
    solve(cp.Problem(cp.Maximize(t), constraints), "max-margin weights")
    return np.asarray(w.value, dtype=np.float64), float(t.value)  # type: ignore[arg-type]
