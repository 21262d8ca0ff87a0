"""The learned reward r = w . phi - c as one value: what the env wrapper, HER, replayed episodes and the
apprentice's early stop all evaluate."""

from dataclasses import dataclass

import numpy as np

from features.expectations import estimate_feature_expectations
from features.maps import FeatureMap


@dataclass(frozen=True)
class LinearReward:
    """r(s) = w . phi(achieved_goal, desired_goal) - offset, with w of unit norm.

    With a fixed horizon (no termination) neither a positive scale of w nor a constant changes the
    optimal policy, but both change how TD3 learns. Unit norm keeps rewards in a fixed range. The offset
    is the sum of w's positive components, the largest value w . phi can take on [0, 1]^k, so r <= 0
    everywhere and the critic's near-zero initialisation is optimistic, driving exploration as the
    sparse task reward does. When every component of w is non-negative (the first w, which points from
    the random policy towards the expert), the best reward is exactly 0, reached at the goal; with a
    mixed-sign w (later max-margin steps) no state may reach 0, and r <= 0 is only an upper bound.

    Attributes:
        feature_map: phi, mapping goals of shape (..., 3) to features of shape (..., k).
        w: shape (k,), unit norm.
        offset: the constant c.
    """

    feature_map: FeatureMap
    w: np.ndarray
    offset: float

    @classmethod
    def for_apprentice(cls, feature_map: FeatureMap, w: np.ndarray) -> "LinearReward":
        """The reward an apprentice is trained on for loop weights ``w`` (any non-zero norm)."""
        w = np.asarray(w, dtype=np.float64)
        norm = float(np.linalg.norm(w))
        if w.shape != (feature_map.dim,) or not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"reward weights must be {feature_map.dim} finite numbers, not all 0; got {w}")
        w_unit = w / norm
        return cls(feature_map, w_unit, float(np.clip(w_unit, 0.0, None).sum()))

    def scaled(self, factor: float) -> "LinearReward":
        """The same reward times ``factor`` > 0: the same optimal policies, another scale to learn on."""
        return LinearReward(self.feature_map, self.w * factor, self.offset * factor)

    def __call__(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Rewards of shape (...) for goals of shape (..., 3)."""
        return self.feature_map(achieved_goal, desired_goal) @ self.w - self.offset

    def gap_to(
        self, mu_expert: np.ndarray, achieved_goal: np.ndarray, desired_goal: np.ndarray, gamma: float
    ) -> float:
        """w . (mu_E - mu) for mu estimated from episodes of states s_0 .. s_T, shape (E, T + 1, 3).

        Abbeel & Ng's analysis asks of each RL step only a policy with w . mu >= w . mu_E up to a
        tolerance; a gap at or below that tolerance means the apprentice has done its part.
        """
        phi = self.feature_map(achieved_goal[:, 1:], desired_goal[:, 1:])  # states reached after actions
        return float(self.w @ (mu_expert - estimate_feature_expectations(phi, gamma).mu))
