"""The apprenticeship-learning loop of Abbeel & Ng (2004), over abstract training and estimation steps;
MWAL (Syed & Schapire 2007) runs in the same loop with its own weight rule.

The loop knows nothing of simulators or SB3: it is handed two callables, so tests run it on a tabular
MDP and the CLI runs it on the Panda arm.
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from common.errors import NumericalError
from irl.maths.iteration import Iteration
from irl.maths.max_margin import max_margin_weights
from irl.maths.methods import METHODS, Method
from irl.maths.mwal import mwal_weights
from irl.maths.projection import projection_weights

WeightRule = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, float]]


def weight_rule(method: Method, max_iterations: int, constant_mu: float) -> WeightRule:
    """(mu_E, mu^(0..n)) -> (w, t) of ``method``; MWAL also needs its number of rounds and mu of 1."""
    if method == "max-margin":
        return max_margin_weights
    if method == "projection":
        return projection_weights
    if method == "mwal":
        return lambda mu_expert, mus: mwal_weights(mu_expert, mus, max_iterations, constant_mu)
    raise ValueError(f"unknown IRL method {method!r}; choose one of {', '.join(METHODS)}")


@dataclass(frozen=True)
class LoopResult:
    """The finished loop: every policy, the final margin and why it stopped."""

    iterations: tuple[Iteration, ...]
    final_w: np.ndarray
    final_t: float
    stop_reason: Literal["converged", "max_iterations"]


# train(i, w) -> metrics: trains apprentice i on r = w.phi and keeps it where estimate can find it.
TrainApprentice = Callable[[int, np.ndarray], dict[str, Any]]
# estimate(i) -> (mu, stderr) of policy i from fresh rollouts; i = 0 is the random policy.
EstimateMu = Callable[[int], tuple[np.ndarray, np.ndarray]]


def run_irl(
    *,
    method: Method,
    mu_expert: np.ndarray,
    train_apprentice: TrainApprentice,
    estimate_mu: EstimateMu,
    epsilon: float,
    max_iterations: int,
    done: Sequence[Iteration] = (),
    on_iteration: Callable[[Iteration], None] = lambda _: None,
    constant_mu: float = 1.0,
) -> LoopResult:
    """Alternate weight selection and apprentice training until t <= epsilon or the budget is spent.

    Args:
        method: "max-margin", "projection" or "mwal".
        mu_expert: mu_E, shape (k,).
        train_apprentice: see :data:`TrainApprentice`.
        estimate_mu: see :data:`EstimateMu`.
        epsilon: stop once the margin t^(i) <= epsilon.
        max_iterations: at most this many apprentices are trained.
        done: iterations finished by an earlier, interrupted run (0, 1, ... in order); they are reused.
        on_iteration: called with each new iteration as soon as it is finished, to persist it.
        constant_mu: mu of the constant feature 1 (1 - gamma^T for T steps, 1 without end): MWAL pairs
            every feature with its complement (see :mod:`irl.maths.mwal`).
    """
    weights_of = weight_rule(method, max_iterations, constant_mu)
    iterations = list(done)
    if [it.index for it in iterations] != list(range(len(iterations))):
        raise ValueError("finished iterations must be numbered 0, 1, 2, ... without gaps")
    if not iterations:
        mu, stderr = estimate_mu(0)
        if not np.all(np.isfinite(mu)):
            raise NumericalError(
                "the random policy's feature expectations are not finite; check the feature map"
            )
        iterations.append(Iteration(index=0, w=None, t=None, mu=mu, mu_stderr=stderr))
        on_iteration(iterations[0])

    while True:
        w, t = weights_of(mu_expert, np.stack([it.mu for it in iterations]))
        if t <= epsilon:
            return LoopResult(tuple(iterations), w, t, "converged")
        if len(iterations) > max_iterations:
            return LoopResult(tuple(iterations), w, t, "max_iterations")
        if not np.all(np.isfinite(w)):
            raise NumericalError(
                f"{method} produced non-finite reward weights {w}; finished iterations are kept"
            )
        index = len(iterations)
        metrics = train_apprentice(index, w)
        mu, stderr = estimate_mu(index)
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(stderr))):
            raise NumericalError(
                f"apprentice {index} has non-finite feature expectations (its training diverged); "
                "finished iterations are kept; lower the apprentice learning_rate and rerun"
            )
        iteration = Iteration(index=index, w=w, t=t, mu=mu, mu_stderr=stderr, metrics=metrics)
        iterations.append(iteration)
        on_iteration(iteration)
