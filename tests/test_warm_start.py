"""Which earlier apprentice a warm start begins from."""

import numpy as np
import pytest

from irl.pipeline.apprentice_steps import warm_start_parent

MU_E = np.array([0.74, 0.001])
SE = np.array([0.003, 0.003])
# seed 2 of the `avoid` curve: a straight reacher through the zone, and one that never reaches
APPRENTICES = {1: (np.array([0.826, 0.037]), SE), 2: (np.array([0.0, 0.0]), np.zeros(2))}
STYLE_HEAVY = np.array([0.044, -0.999])


def test_the_best_under_w_can_be_the_apprentice_that_never_reaches():
    assert warm_start_parent("best", STYLE_HEAVY, APPRENTICES, MU_E) == 2


def test_nearest_of_best_breaks_a_tie_within_noise_towards_the_expert():
    assert warm_start_parent("nearest-of-best", STYLE_HEAVY, APPRENTICES, MU_E) == 1


@pytest.mark.parametrize("rule", ["best", "nearest-of-best"])
def test_a_clear_best_under_w_is_kept_by_either_rule(rule):
    """Under a w that weighs reaching, the reacher wins by far more than the noise."""
    assert warm_start_parent(rule, np.array([0.98, -0.19]), APPRENTICES, MU_E) == 1
    assert warm_start_parent(rule, np.array([-0.13, -0.99]), APPRENTICES, MU_E) == 2


def test_the_tie_widens_with_the_noise():
    """The same two apprentices, estimated from far fewer episodes: no longer a clear best."""
    noisy = {j: (mu, se + 0.1) for j, (mu, se) in APPRENTICES.items()}
    w = np.array([-0.13, -0.99])
    assert warm_start_parent("nearest-of-best", w, APPRENTICES, MU_E) == 2
    assert warm_start_parent("nearest-of-best", w, noisy, MU_E) == 1
