"""Apprenticeship learning via inverse RL (Abbeel & Ng, ICML 2004): the IRL steps and their loop.

The maths here depends on numpy and cvxpy only; SB3 is wired in by :mod:`irl.stages`.
"""

from irl.errors import NumericalError, SolverError, UserError
from irl.loop import METHODS, Iteration, LoopResult, run_irl
from irl.max_margin import max_margin_weights
from irl.mixture import mixture_weights
from irl.projection import projection_weights

__all__ = [
    "METHODS",
    "Iteration",
    "LoopResult",
    "NumericalError",
    "SolverError",
    "UserError",
    "max_margin_weights",
    "mixture_weights",
    "projection_weights",
    "run_irl",
]
