"""How far an apprentice falls short of the expert under its own reward: the RL step's own error.

Abbeel & Ng's guarantee assumes the RL step returns a policy optimal for r = w . phi. The expert is a
feasible policy, so an optimal apprentice pi_i for w_i has w_i . mu_i >= w_i . mu_E. Along the unit
u_i = w_i / ||w_i||, the shortfall s_i = u_i . (mu_E - mu_i) is then at most noise: a larger one is the
learner's failure, not the IRL's, and the margins the loop reads after it measure the learner.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Shortfall:
    """s = u . (mu_E - mu) along the unit reward u, with its standard error from both estimates."""

    value: float
    stderr: float

    def exceeds(self, tolerance: float) -> bool:
        """Whether the shortfall is more than ``tolerance`` (the apprentice's early-stop gap, which lets
        training end that far short) and twice its standard error (noise) explain."""
        return self.value > tolerance + 2.0 * self.stderr


def shortfall(
    w: np.ndarray, mu_expert: np.ndarray, expert_stderr: np.ndarray, mu: np.ndarray, mu_stderr: np.ndarray
) -> Shortfall:
    """The shortfall of an apprentice with feature expectations ``mu`` trained on ``w``.

    The two estimates come from independent rollouts, so the variance of u . (mu_E - mu) is
    sum_k u_k^2 (stderr(mu_E)_k^2 + stderr(mu)_k^2).
    """
    u = np.asarray(w, dtype=np.float64) / np.linalg.norm(w)
    gap = np.asarray(mu_expert, dtype=np.float64) - np.asarray(mu, dtype=np.float64)
    variance = np.sum(u**2 * (np.asarray(expert_stderr) ** 2 + np.asarray(mu_stderr) ** 2))
    return Shortfall(value=float(u @ gap), stderr=float(np.sqrt(variance)))
