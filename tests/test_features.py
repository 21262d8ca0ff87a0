import numpy as np
import pytest

from features import (
    FEATURE_MAPS,
    LinearReward,
    UnknownFeatureMapError,
    estimate_feature_expectations,
    get_feature_map,
)
from features.maps import REACH_THRESHOLD


def _sample_goals(rng, n):
    desired = rng.uniform([-0.15, -0.15, 0.0], [0.15, 0.15, 0.3], size=(n, 3))
    # Half the points near the goal, so both sides of the threshold are well covered.
    scale = np.where(rng.random((n, 1)) < 0.5, 0.05, 0.3)
    return desired + rng.normal(size=(n, 3)) * scale, desired


@pytest.mark.parametrize("name", sorted(FEATURE_MAPS))
def test_maps_are_bounded_vectorised_and_named(name):
    phi = get_feature_map(name)
    achieved, desired = _sample_goals(np.random.default_rng(0), 600)
    flat = phi(achieved, desired)
    assert flat.shape == (600, phi.dim) and len(phi.component_names) == phi.dim
    assert np.all((flat >= 0) & (flat <= 1))
    batched = phi(achieved.reshape(20, 30, 3), desired.reshape(20, 30, 3))
    np.testing.assert_allclose(batched.reshape(600, -1), flat)


@pytest.mark.parametrize("name", sorted(FEATURE_MAPS))
def test_true_sparse_reward_is_affine_in_phi(name):
    """Realisability: panda-gym's reward -(d > threshold) = theta . [phi, 1] exactly."""
    phi = get_feature_map(name)
    achieved, desired = _sample_goals(np.random.default_rng(1), 2000)
    distance = np.linalg.norm(achieved - desired, axis=-1)
    true_reward = -(distance > REACH_THRESHOLD).astype(float)
    design = np.column_stack([phi(achieved, desired), np.ones(len(distance))])
    theta, *_ = np.linalg.lstsq(design, true_reward, rcond=None)
    assert np.max(np.abs(design @ theta - true_reward)) < 1e-8
    assert 0 < (distance < REACH_THRESHOLD).mean() < 1  # both classes were sampled


def test_threshold_matches_panda_gym():
    from experts.envs import make_base_env, success_threshold

    env = make_base_env("PandaReach-v3")
    assert success_threshold(env) == REACH_THRESHOLD
    env.close()


def test_unknown_map_names_the_choices():
    with pytest.raises(UnknownFeatureMapError, match="reach_rbf"):
        get_feature_map("raw_xyz")


def test_feature_expectations_of_constant_features():
    gamma, horizon = 0.9, 50
    phi = np.ones((4, horizon, 2)) * np.array([1.0, 0.5])
    est = estimate_feature_expectations(phi, gamma)
    np.testing.assert_allclose(est.mu, (1 - gamma**horizon) * np.array([1.0, 0.5]))
    np.testing.assert_allclose(est.stderr, 0.0)


def test_one_episode_has_the_largest_stderr_a_feature_in_0_1_can_have():
    """Its spread is unknown, not zero: the loop's noise floor must not vanish at N = 1."""
    from features.expectations import SINGLE_EPISODE_STDERR

    est = estimate_feature_expectations(np.full((1, 50, 3), 0.2), 0.95)
    np.testing.assert_allclose(est.stderr, [SINGLE_EPISODE_STDERR] * 3)
    assert est.noise_floor == pytest.approx(0.5 * np.sqrt(3)) and SINGLE_EPISODE_STDERR == 0.5


def test_feature_expectations_discount_order_and_stderr():
    gamma = 0.5
    phi = np.zeros((2, 3, 1))
    phi[0, 0, 0] = 1.0  # reward at t = 0 counts with weight (1 - gamma)
    phi[1, 2, 0] = 1.0  # at t = 2 with (1 - gamma) gamma^2
    est = estimate_feature_expectations(phi, gamma)
    per_episode = np.array([0.5, 0.5 * 0.25])
    np.testing.assert_allclose(est.mu, [per_episode.mean()])
    np.testing.assert_allclose(est.stderr, [per_episode.std(ddof=1) / np.sqrt(2)])
    assert est.episodes == 2


@pytest.mark.parametrize(
    ("phi", "gamma"),
    [
        (np.zeros((0, 5, 2)), 0.9),
        (np.zeros((5, 2)), 0.9),
        (np.full((2, 3, 1), np.nan), 0.9),
        (np.zeros((2, 3, 1)), 1.0),
    ],
)
def test_feature_expectations_reject_bad_input(phi, gamma):
    with pytest.raises(ValueError):
        estimate_feature_expectations(phi, gamma)


def test_linear_reward_is_never_positive_and_zero_at_the_goal_only_for_non_negative_w():
    phi = get_feature_map("reach_rbf")
    rng = np.random.default_rng(0)
    goals = rng.uniform(-0.15, 0.15, size=(500, 3))
    reached = goals + rng.normal(0, 0.1, size=(500, 3))
    positive = LinearReward.for_apprentice(phi, np.array([2.0, 1.0, 0.5, 0.5]))
    assert np.linalg.norm(positive.w) == pytest.approx(1.0)
    assert positive(goals, goals) == pytest.approx(np.zeros(500))  # the best reward, at the goal
    assert np.all(positive(reached, goals) <= 1e-12)
    mixed = LinearReward.for_apprentice(phi, np.array([1.0, -0.5, 0.5, -0.2]))
    rewards = np.concatenate([mixed(reached, goals), mixed(goals, goals)])
    assert np.all(rewards <= 1e-12) and rewards.max() < -0.1  # an upper bound, not reached
    with pytest.raises(ValueError, match="not all 0"):
        LinearReward.for_apprentice(phi, np.zeros(4))


def test_linear_reward_gap_to_the_expert_is_w_dot_mu_difference():
    phi, gamma = get_feature_map("reach_rbf"), 0.95
    reward = LinearReward.for_apprentice(phi, np.ones(4))
    goal = np.full((3, 51, 3), 0.1)
    mu_on_goal = np.full(4, 1 - gamma**50)  # phi = 1 everywhere: (1 - gamma) sum_{t < T} gamma^t
    for gap in (-0.5, 0.099, 0.101):
        assert reward.gap_to(mu_on_goal + gap * reward.w, goal, goal, gamma) == pytest.approx(gap)
    far = goal + 1.0  # phi ~ 0: the whole of w . mu_E is missing
    assert reward.gap_to(mu_on_goal, far, goal, gamma) == pytest.approx(reward.w @ mu_on_goal, abs=1e-6)
