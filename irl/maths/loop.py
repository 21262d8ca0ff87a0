"""The apprenticeship-learning loop of Abbeel & Ng (2004), over abstract training and estimation steps.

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
from irl.maths.projection import projection_weights

WEIGHT_RULES: dict[str, Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, float]]] = {
    "max-margin": max_margin_weights,
    "projection": projection_weights,
}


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
) -> LoopResult:
    """Alternate weight selection and apprentice training until t <= epsilon or the budget is spent.

    Args:
        method: "max-margin" or "projection".
        mu_expert: mu_E, shape (k,).
        train_apprentice: see :data:`TrainApprentice`.
        estimate_mu: see :data:`EstimateMu`.
        epsilon: stop once the margin t^(i) <= epsilon.
        max_iterations: at most this many apprentices are trained.
        done: iterations finished by an earlier, interrupted run (0, 1, ... in order); they are reused.
        on_iteration: called with each new iteration as soon as it is finished, to persist it.
    """
    if method not in WEIGHT_RULES:
        raise ValueError(f"unknown IRL method {method!r}; choose one of {', '.join(METHODS)}")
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

    weights_of = WEIGHT_RULES[method]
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
