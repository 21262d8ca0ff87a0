import cvxpy as cp
import numpy as np
import pytest

from common.errors import SolverError
from irl.maths.iteration import mean_unit_weights
from irl.maths.max_margin import max_margin_weights
from irl.maths.mixture import best_mixture_weights, mixture_weights
from irl.maths.mwal import mwal_beta, mwal_weights, oriented
from irl.maths.projection import projected_mu_bar, projection_weights
from irl.maths.solver import solve


def test_max_margin_single_point_is_the_direction_to_the_expert():
    w, t = max_margin_weights(np.array([1.0, 1.0]), np.array([[0.0, 0.0]]))
    assert t == pytest.approx(np.sqrt(2), abs=1e-6)
    np.testing.assert_allclose(w, [1 / np.sqrt(2)] * 2, atol=1e-6)


def test_max_margin_two_points_known_distance_to_segment():
    # mu_E = (1, 1); hull = segment from (1, 0) to (0, 1); nearest point (0.5, 0.5).
    mus = np.array([[1.0, 0.0], [0.0, 1.0]])
    w, t = max_margin_weights(np.array([1.0, 1.0]), mus)
    assert t == pytest.approx(np.sqrt(0.5), abs=1e-6)
    np.testing.assert_allclose(w, [1 / np.sqrt(2)] * 2, atol=1e-5)
    lam = mixture_weights(np.array([1.0, 1.0]), mus)
    np.testing.assert_allclose(lam, [0.5, 0.5], atol=1e-6)


def test_mixture_nearest_vertex():
    # mu_E = (2, 0): nearest hull point of the triangle is the vertex (1, 0).
    mus = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    lam = mixture_weights(np.array([2.0, 0.0]), mus)
    np.testing.assert_allclose(lam, [1.0, 0.0, 0.0], atol=1e-6)


def test_max_margin_is_zero_inside_the_hull():
    mus = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    _, t = max_margin_weights(np.array([0.2, 0.2]), mus)
    assert t == pytest.approx(0.0, abs=1e-6)
    lam = mixture_weights(np.array([0.2, 0.2]), mus)
    np.testing.assert_allclose(lam @ mus, [0.2, 0.2], atol=1e-6)


def test_best_mixture_within_noise_leans_to_what_w_rates_higher():
    # mu_E between a slower apprentice (0.4) and a quicker one (0.6): the nearest mixture blends them.
    mu_expert, mus, w = np.array([0.5, 0.0]), np.array([[0.4, 0.0], [0.6, 0.0]]), np.array([1.0, 0.0])
    np.testing.assert_allclose(mixture_weights(mu_expert, mus), [0.5, 0.5], atol=1e-6)
    np.testing.assert_allclose(best_mixture_weights(mu_expert, mus, w, 0.15), [0.0, 1.0], atol=1e-6)
    # Within 0.05 only: the point 0.05 beyond mu_E on the quicker side, mu = (0.55, 0).
    np.testing.assert_allclose(best_mixture_weights(mu_expert, mus, w, 0.05), [0.25, 0.75], atol=1e-5)
    np.testing.assert_allclose(best_mixture_weights(mu_expert, mus, -w, 0.05), [0.75, 0.25], atol=1e-5)


def test_best_mixture_is_the_nearest_where_the_radius_allows_no_other():
    mus = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    mu_expert = np.array([2.0, 0.0])  # nearest: the vertex (1, 0), at distance 1
    lam = best_mixture_weights(mu_expert, mus, np.array([0.0, 1.0]), 0.5)
    np.testing.assert_allclose(lam, mixture_weights(mu_expert, mus), atol=1e-9)


def test_best_mixture_stays_within_the_radius_and_rates_at_least_the_nearest():
    rng = np.random.default_rng(1)
    for _ in range(10):
        k = int(rng.integers(2, 5))
        mus, mu_expert = rng.uniform(0, 1, size=(5, k)), rng.uniform(0.3, 0.7, size=k)
        w, radius = rng.normal(size=k), float(rng.uniform(0.01, 0.3))
        nearest, best = mixture_weights(mu_expert, mus), best_mixture_weights(mu_expert, mus, w, radius)
        assert np.all(best >= 0) and best.sum() == pytest.approx(1.0)
        d_nearest = np.linalg.norm(mu_expert - nearest @ mus)
        assert np.linalg.norm(mu_expert - best @ mus) <= max(radius, d_nearest) + 1e-6
        assert w @ (best @ mus) >= w @ (nearest @ mus) - 1e-6


def test_mean_unit_weights_weighs_every_w_alike():
    np.testing.assert_allclose(mean_unit_weights(np.array([[3.0, 0.0], [0.0, -0.5]])), [0.5, -0.5])


def test_invariants_on_random_problems():
    rng = np.random.default_rng(0)
    for _ in range(10):
        k = int(rng.integers(2, 6))
        mus = rng.uniform(0, 0.6, size=(6, k))
        mu_expert = rng.uniform(0.5, 1.0, size=k)
        previous = np.inf
        for n in range(1, 7):
            w, t = max_margin_weights(mu_expert, mus[:n])
            lam = mixture_weights(mu_expert, mus[:n])
            assert np.all(lam >= 0) and lam.sum() == pytest.approx(1.0)
            hull_distance = np.linalg.norm(mu_expert - lam @ mus[:n])
            if hull_distance > 1e-4:  # mu_E outside the hull: LP duality makes them equal
                assert t == pytest.approx(hull_distance, rel=1e-4, abs=1e-6)
            assert np.linalg.norm(w) <= 1 + 1e-6
            assert t <= previous + 1e-7  # adding policies never increases the margin
            previous = t


def test_projection_first_step_and_recursion_by_hand():
    mu_expert = np.array([1.0, 1.0])
    w, t = projection_weights(mu_expert, np.array([[0.0, 0.0]]))
    np.testing.assert_allclose(w, [1.0, 1.0])
    assert t == pytest.approx(np.sqrt(2))
    # mu^(1) = (2, 0): mu_bar moves to the projection of (1, 1) onto the line (0,0)-(2,0), i.e. (1, 0).
    mus = np.array([[0.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(projected_mu_bar(mu_expert, mus), [1.0, 0.0])
    w, t = projection_weights(mu_expert, mus)
    np.testing.assert_allclose(w, [0.0, 1.0])
    assert t == pytest.approx(1.0)
    # mu^(2) = (1, 2): the line from (1, 0) to (1, 2) passes through mu_E, so t = 0.
    w, t = projection_weights(mu_expert, np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 2.0]]))
    assert t == pytest.approx(0.0, abs=1e-12)


def test_projection_ignores_a_repeated_point():
    mus = np.array([[0.0, 0.0], [0.0, 0.0]])
    w, _ = projection_weights(np.array([1.0, 0.0]), mus)
    np.testing.assert_allclose(w, [1.0, 0.0])


@pytest.mark.parametrize("fn", [max_margin_weights, projection_weights, mixture_weights])
@pytest.mark.parametrize(
    ("mu_expert", "mus"),
    [
        (np.array([1.0, 0.0]), np.zeros((0, 2))),  # no rows
        (np.array([1.0, 0.0]), np.zeros((2, 3))),  # wrong width
        (np.array([1.0, np.nan]), np.zeros((2, 2))),  # NaN expert
        (np.array([1.0, 0.0]), np.array([[0.0, np.inf]])),  # infinite mu
    ],
)
def test_inputs_are_validated(fn, mu_expert, mus):
    with pytest.raises(ValueError):
        fn(mu_expert, mus)


def test_mwal_update_by_hand():
    """Syed & Schapire's update written out for k = 2 features (4 with their complements), T = 4."""
    mu_expert = np.array([0.8, 0.1])
    mus = np.array([[0.2, 0.3], [0.6, 0.2]])  # mu^(0) (round 0), then apprentice 1
    beta = 1 / (1 + np.sqrt(2 * np.log(4) / 4))
    assert mwal_beta(4, 4) == pytest.approx(beta) == pytest.approx(0.5456863298432674)
    # Oriented mu (phi, 1 - phi): expert (0.8, 0.1, 0.2, 0.9); G = (mu - mu_E + 1) / 2 per round:
    g0 = np.array([0.2, 0.6, 0.8, 0.4])  # from (0.2, 0.3, 0.8, 0.7)
    g1 = np.array([0.4, 0.55, 0.6, 0.45])  # from (0.6, 0.2, 0.4, 0.8)
    weights = np.ones(4) * beta**g0 * beta**g1
    weights /= weights.sum()
    np.testing.assert_allclose(
        weights, [0.3132722288032543, 0.22451253199733487, 0.19296402807310603, 0.2692512111263048]
    )
    w, t = mwal_weights(mu_expert, mus, rounds=4)
    np.testing.assert_allclose(w, [weights[0] - weights[2], weights[1] - weights[3]])
    np.testing.assert_allclose(w, [0.12030820073014825, -0.04473867912896992])
    assert t == pytest.approx(0.2)  # max |mu_E - mean of the apprentices| = |0.8 - 0.6|
    # Before any apprentice, t is measured on mu^(0) and w comes from round 0 alone.
    w0, t0 = mwal_weights(mu_expert, mus[:1], rounds=4)
    assert t0 == pytest.approx(0.6) and w0[0] > 0 > w0[1]


def test_mwal_pairs_each_feature_with_its_complement_over_a_finite_horizon():
    gamma, horizon = 0.95, 50
    mass = 1 - gamma**horizon  # mu of the constant feature 1 over 50 steps
    np.testing.assert_allclose(oriented(np.array([0.3, 0.0]), mass), [0.3, 0.0, mass - 0.3, mass])
    # The expert's own mu gives every oriented component the same G = 1/2: weights stay uniform, w = 0.
    w, t = mwal_weights(np.array([0.4, 0.2]), np.array([[0.4, 0.2], [0.4, 0.2]]), 5, mass)
    np.testing.assert_allclose(w, 0.0, atol=1e-12)
    assert t == 0.0


def test_solver_failure_is_a_clear_error():
    x = cp.Variable()
    with pytest.raises(SolverError, match="infeasible"):
        solve(cp.Problem(cp.Minimize(x), [x >= 1, x <= 0]), "test problem")
