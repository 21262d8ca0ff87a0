"""MWAL: the multiplicative-weights apprenticeship learner of Syed & Schapire (NIPS 2007), no solver.

The reward is w . phi with w on the probability simplex over features that are all "more is better".
Each phi_i of this project lies in [0, 1] but may be good or bad for the expert (a style feature is
bad), so every component is paired with its complement 1 - phi_i: 2k oriented features, and a weight
vector (a, b) on their simplex is the reward sum_i (a_i - b_i) phi_i plus a constant, which changes no
policy over a fixed horizon. The apprentice trains on w = a - b.

Normalisation. The paper's features lie in [-1, 1] and its G = ((1 - gamma)(mu_i - mu_E,i) + 2) / 4
maps the gap of the (1 - gamma)-normalised expectations, in [-2, 2], onto [0, 1]. Here mu is already
(1 - gamma)-normalised and each oriented feature lies in [0, 1], so the gap lies in [-1, 1] and the
same map onto [0, 1] is G = (mu_i - mu_E,i + 1) / 2 (what the paper's G gives for features 2 phi - 1).

Rounds. beta = 1 / (1 + sqrt(2 ln(2k) / T)) for T rounds (the iteration budget) and W <- W * beta^G
after each apprentice. The paper starts from a uniform W, which with paired features is the constant
reward w = 0; here the random policy pi^(0), where the other two methods start too, plays round 0, so
the first apprentice already trains on W = beta^G(mu^(0)). The output is the uniform mixture of the
apprentices pi^(1..n), as in the paper.
"""

import numpy as np

from irl.maths.checks import check_mus
from irl.maths.mixture import fit_mixture


def oriented(mu: np.ndarray, constant_mu: float) -> np.ndarray:
    """mu of the 2k oriented features (phi, 1 - phi) from mu of phi, shape (..., 2k).

    ``constant_mu`` is mu of the constant feature 1: 1 - gamma^T for episodes of T steps, 1 without end.
    """
    return np.concatenate([mu, constant_mu - mu], axis=-1)


def mwal_beta(components: int, rounds: int) -> float:
    """The paper's beta = 1 / (1 + sqrt(2 ln k / T)) for k oriented components and T rounds."""
    return 1.0 / (1.0 + np.sqrt(2.0 * np.log(components) / rounds))


def mwal_weights(
    mu_expert: np.ndarray, mus: np.ndarray, rounds: int, constant_mu: float = 1.0
) -> tuple[np.ndarray, float]:
    """MWAL's next reward weights w (shape (k,)) and the current gap t.

    Args:
        mu_expert: mu_E, shape (k,), components in [0, ``constant_mu``].
        mus: mu^(0) (the random policy: round 0 of the weights) to mu^(n) (the apprentices), shape (n+1, k).
        rounds: T, the number of apprentices MWAL may train (its beta depends on it).
        constant_mu: mu of the constant feature 1 (see :func:`oriented`).

    Returns:
        (w, t): w = a - b from W = beta^(sum of G over the policies so far), normalised onto the simplex;
        t = max over the simplex of w . (mu_E - mu_mix) for the uniform mixture of the apprentices (of
        mu^(0) before the first), which with paired features is ||mu_E - mu_mix||_inf.
    """
    mu_expert, mus = check_mus(mu_expert, mus)
    k = mu_expert.size
    gaps = oriented(mus, constant_mu) - oriented(mu_expert, constant_mu)  # (n+1, 2k), in [-1, 1]
    g = np.clip((gaps + 1.0) / 2.0, 0.0, 1.0)  # clipped: Monte-Carlo mu can stray a hair out of range
    log_w = np.log(mwal_beta(2 * k, rounds)) * g.sum(axis=0)
    weights = np.exp(log_w - log_w.max())
    weights /= weights.sum()
    mixture = fit_mixture(mu_expert, mus[1:] if len(mus) > 1 else mus[:1], uniform=True)
    return weights[:k] - weights[k:], float(np.abs(mu_expert - mixture.mu).max())
