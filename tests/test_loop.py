"""The IRL loop on a tabular gridworld, where optimal policies and mu are computed exactly."""

import numpy as np
import pytest

from irl.config import Config
from irl.maths.iteration import Iteration
from irl.maths.loop import LoopResult, run_irl
from irl.maths.methods import METHODS
from irl.maths.mixture import mixture_weights
from irl.pipeline.learn import history_record

SIZE, GAMMA = 5, 0.9
MOVES = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)]


def _transitions():
    n = SIZE * SIZE
    P = np.zeros((len(MOVES), n, n))
    for s in range(n):
        r, c = divmod(s, SIZE)
        for a, (dr, dc) in enumerate(MOVES):
            nr, nc = min(max(r + dr, 0), SIZE - 1), min(max(c + dc, 0), SIZE - 1)
            P[a, s, nr * SIZE + nc] = 1.0
    return P


P = _transitions()
CELLS = np.arange(SIZE * SIZE)
# k = 4 features in [0, 1]: at the goal corner, on the top row, on the left column, near the centre.
PHI = np.stack(
    [
        CELLS == SIZE * SIZE - 1,
        CELLS // SIZE == 0,
        CELLS % SIZE == 0,
        (np.abs(CELLS // SIZE - 2) + np.abs(CELLS % SIZE - 2)) <= 1,
    ],
    axis=1,
).astype(float)
START = np.full(SIZE * SIZE, 1.0 / (SIZE * SIZE))


def optimal_policy(w):
    """Deterministic greedy policy of r(s, a) = w . phi(s') by value iteration, shape (states,)."""
    reward_next = PHI @ w
    V = np.zeros(SIZE * SIZE)
    for _ in range(500):
        Q = P @ (reward_next + GAMMA * V)  # (actions, states)
        V = Q.max(axis=0)
    return Q.argmax(axis=0)


def mu_of(policy_matrix):
    """Exact mu = (1 - gamma) d0 P_pi (I - gamma P_pi)^-1 phi for a (states, states) transition matrix."""
    occupancy = np.linalg.solve((np.eye(len(START)) - GAMMA * policy_matrix).T, START)
    return (1 - GAMMA) * occupancy @ policy_matrix @ PHI


def matrix_of(policy):
    return P[policy, CELLS]


RANDOM_MATRIX = P.mean(axis=0)
TRUE_W = np.array([1.0, -0.5, -0.5, 0.0])
MU_EXPERT = mu_of(matrix_of(optimal_policy(TRUE_W)))


def _tabular_steps():
    policies = {}

    def train(index, w):
        policies[index] = optimal_policy(w)
        return {"timesteps": 1}

    def estimate(index):
        matrix = RANDOM_MATRIX if index == 0 else matrix_of(policies[index])
        return mu_of(matrix), np.zeros(PHI.shape[1])

    return train, estimate


@pytest.mark.parametrize("method", ["max-margin", "projection"])
def test_loop_recovers_the_expert_on_a_gridworld(method):
    train, estimate = _tabular_steps()
    result = run_irl(
        method=method,
        mu_expert=MU_EXPERT,
        train_apprentice=train,
        estimate_mu=estimate,
        epsilon=1e-2,
        max_iterations=30,
    )
    assert result.stop_reason == "converged"
    assert result.final_t <= 1e-2
    mus = np.stack([it.mu for it in result.iterations[1:]])
    lam = mixture_weights(MU_EXPERT, mus)
    assert np.linalg.norm(MU_EXPERT - lam @ mus) <= 1e-2 + 1e-6
    # Margins never grow: max-margin's t is the distance from mu_E to a hull that only grows, and
    # projection's t = ||mu_E - mu_bar|| shrinks with each projection onto [mu_bar, mu_i].
    ts = [it.t for it in result.iterations[1:]] + [result.final_t]
    assert len(ts) >= 3 and all(b <= a + 1e-7 for a, b in zip(ts, ts[1:], strict=False))


def value(mu, w=TRUE_W):
    return float(w @ mu)


def test_mwal_uniform_mixture_is_nearly_as_good_as_the_expert_on_a_gridworld():
    """MWAL's guarantee (Syed & Schapire 2007, Thm. 2): the uniform mixture of its T best responses
    does about as well as the expert under every reward on the simplex of paired features, the true
    reward included, with a gap that shrinks like sqrt(ln k / T)."""
    gaps, ts = {}, {}
    for rounds in (5, 40):
        train, estimate = _tabular_steps()
        result = run_irl(
            method="mwal",
            mu_expert=MU_EXPERT,
            train_apprentice=train,
            estimate_mu=estimate,
            epsilon=1e-9,
            max_iterations=rounds,
        )
        assert result.stop_reason == "max_iterations" and len(result.iterations) == rounds + 1
        mu_mix = np.stack([it.mu for it in result.iterations[1:]]).mean(axis=0)
        assert result.final_t == pytest.approx(np.abs(MU_EXPERT - mu_mix).max())
        gaps[rounds], ts[rounds] = value(MU_EXPERT) - value(mu_mix), result.final_t
    random_gap = value(MU_EXPERT) - value(mu_of(RANDOM_MATRIX))
    assert max(gaps.values()) <= 0.05 * random_gap  # as good as the expert under the true reward
    assert ts[40] < ts[5] and ts[40] <= 0.01  # and closer in every component with more rounds


@pytest.mark.parametrize("method", METHODS)
def test_loop_resumes_to_the_same_history(method):
    train, estimate = _tabular_steps()
    kwargs = dict(method=method, mu_expert=MU_EXPERT, epsilon=1e-9, max_iterations=4)
    full = run_irl(train_apprentice=train, estimate_mu=estimate, **kwargs)
    train2, estimate2 = _tabular_steps()
    for it in full.iterations[1:3]:
        train2(it.index, it.w)  # the resumed run gets its finished apprentices back
    seen = []
    resumed = run_irl(
        train_apprentice=train2,
        estimate_mu=estimate2,
        done=full.iterations[:3],
        on_iteration=seen.append,
        **kwargs,
    )
    assert [it.index for it in seen] == [3, 4]
    for a, b in zip(full.iterations, resumed.iterations, strict=True):
        np.testing.assert_allclose(a.mu, b.mu)
        if a.w is not None:
            np.testing.assert_allclose(a.w, b.w, atol=1e-6)


def test_budget_stops_the_loop_and_rejects_gaps():
    train, estimate = _tabular_steps()
    result = run_irl(
        method="projection",
        mu_expert=MU_EXPERT,
        train_apprentice=train,
        estimate_mu=estimate,
        epsilon=1e-12,
        max_iterations=1,
    )
    assert result.stop_reason == "max_iterations" and len(result.iterations) == 2
    with pytest.raises(ValueError, match="without gaps"):
        run_irl(
            method="projection",
            mu_expert=MU_EXPERT,
            train_apprentice=train,
            estimate_mu=estimate,
            epsilon=0.1,
            max_iterations=3,
            done=result.iterations[1:],
        )


def test_the_loop_stops_at_epsilon_or_at_mu_e_noise_along_a_direction_where_larger():
    from irl.config import load_config
    from irl.pipeline.learn import stop_threshold
    from tests.conftest import CONFIGS

    config = load_config(CONFIGS / "reach_avoid.toml")  # epsilon 0.005, two components
    at_100 = {"mu": [0.7, 0.1], "noise_floor": 0.0067}  # the style runs' noise floor with 100 episodes
    assert stop_threshold(config, at_100) == 0.005  # the shipped runs stop as before
    at_1 = {"mu": [0.7, 0.1], "noise_floor": 0.067}  # one episode: ten times the noise
    assert stop_threshold(config, at_1) == pytest.approx(0.067 / 2**0.5)
    off = load_config(CONFIGS / "reach_avoid.toml", ["irl.noise_floor_factor=0"])
    assert stop_threshold(off, at_1) == 0.005


def test_the_history_holds_the_mixture_its_rule_picks():
    # Two apprentices either side of mu_E: the nearest mixture blends them, "best-within-noise" takes
    # the one the mean of their unit w rates higher, as mu_E's noise allows (2 x its noise floor = 0.2).
    iterations = (
        Iteration(index=0, w=None, t=None, mu=np.array([0.0, 0.0]), mu_stderr=np.zeros(2)),
        Iteration(index=1, w=np.array([1.0, 0.0]), t=0.5, mu=np.array([0.6, 0.0]), mu_stderr=np.zeros(2)),
        Iteration(index=2, w=np.array([0.0, 1.0]), t=0.1, mu=np.array([0.4, 0.0]), mu_stderr=np.zeros(2)),
    )
    result = LoopResult(iterations, final_w=np.array([0.0, 1.0]), final_t=0.0, stop_reason="converged")
    expert = {
        "mu": [0.5, 0.0],
        "stderr": [0.1, 0.0],
        "noise_floor": 0.1,
        "feature_map": "m",
        "components": ["a", "b"],
    }

    def mixture(rule):
        config = Config()
        config.irl.mixture = rule
        return history_record("max-margin", config, expert, result, wall=1.0).mixture

    np.testing.assert_allclose(mixture("nearest").lam, [0.5, 0.5], atol=1e-6)
    best = mixture("best-within-noise")
    np.testing.assert_allclose(best.lam, [1.0, 0.0], atol=1e-6)
    assert best.over.endswith("of those within 0.2000 of mu_E, the best under the mean of their unit w")
