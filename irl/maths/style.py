"""How a policy keeps a style, and how close a learned reward w . phi is to the true one w* . phi."""

from typing import Any

import numpy as np

from features.styles import GOAL_HIGH, GOAL_LOW, Style
from irl.maths.stats import wilson_interval


def summarise_style(
    style: Style, achieved_goal: np.ndarray, desired_goal: np.ndarray, final_success: np.ndarray | None = None
) -> dict[str, Any]:
    """Style metrics of episodes of states s_0 .. s_T, each of shape (E, T + 1, 3).

    The states reached after actions (s_1 .. s_T) are judged: ``violation_rate`` is the share of
    episodes that ever break the rule (with its Wilson 95% interval), ``mean_violating_steps`` the mean
    count of violating states per episode; with ``final_success`` (E,) ``reached_and_kept_rate``, the
    share that reached the goal without ever breaking the rule (a policy that reaches nothing keeps no
    style), with its interval; for ``avoid`` also the smallest clearance to the zone's surface over all
    episodes (negative: the arm was inside) and its mean per episode.
    """
    violating = style.violating(achieved_goal[:, 1:], desired_goal[:, 1:])
    broken, episodes = int(violating.any(axis=1).sum()), int(violating.shape[0])
    entry: dict[str, Any] = {
        "style": style.name,
        "violation_rate": broken / episodes,
        "violation_ci95": list(wilson_interval(broken, episodes)),
        "mean_violating_steps": float(violating.sum(axis=1).mean()),
    }
    if final_success is not None:  # the one number of a style: it reached the goal and never broke it
        kept = int(np.sum(np.asarray(final_success, dtype=bool) & ~violating.any(axis=1)))
        entry["reached_and_kept_rate"] = kept / episodes
        entry["reached_and_kept_ci95"] = list(wilson_interval(kept, episodes))
    if style.name == "avoid":
        per_episode = style.clearance(achieved_goal[:, 1:]).min(axis=1)
        entry["min_clearance"] = float(per_episode.min())
        entry["mean_min_clearance"] = float(per_episode.mean())
    return entry


def cosine_similarity(w: np.ndarray, w_star: np.ndarray) -> float:
    return float(w @ w_star / (np.linalg.norm(w) * np.linalg.norm(w_star)))


def epic_distance(w: np.ndarray, w_star: np.ndarray, phi: np.ndarray) -> float:
    """EPIC pseudometric (Gleave et al. 2021) of two linear state rewards over the states ``phi`` (N, k).

    For state-only rewards the canonicalisation leaves each reward up to a constant, so the distance is
    D = sqrt((1 - rho) / 2) with rho the Pearson correlation of w . phi and w* . phi over the states:
    the cosine of w and w* weighted by Sigma = Cov(phi). 0 means the same reward up to scale and shift.
    """
    sigma = np.cov(phi, rowvar=False)
    variance, variance_star = float(w @ sigma @ w), float(w_star @ sigma @ w_star)
    if variance <= 1e-15 or variance_star <= 1e-15:
        return float("nan")  # a reward constant over these states has no correlation
    rho = float(np.clip(w @ sigma @ w_star / np.sqrt(variance * variance_star), -1.0, 1.0))
    return float(np.sqrt((1.0 - rho) / 2.0))


def reference_states(style: Style, count: int = 20_000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A fixed sample of (achieved_goal, desired_goal), each (count, 3), to compare rewards over.

    Goals are uniform over the style's feasible goals; half of the end-effector positions are uniform
    over the workspace (5 cm beyond the goal box), half near the goal (Gaussian, 5 cm), so that both the
    distance features and the style feature vary.
    """
    rng = np.random.default_rng(seed)
    goals = rng.uniform(GOAL_LOW, GOAL_HIGH, size=(4 * count, 3))
    goals = goals[style.goal_ok(goals)][:count]
    near = goals + rng.normal(scale=0.05, size=goals.shape)
    anywhere = rng.uniform(GOAL_LOW - 0.05, GOAL_HIGH + 0.05, size=goals.shape)
    achieved = np.where((np.arange(len(goals)) % 2 == 0)[:, None], near, anywhere)
    return achieved, goals
