"""Solving a cvxpy problem and insisting on an optimal status."""

import cvxpy as cp

from common.errors import SolverError

SOLVER = cp.CLARABEL


def solve(problem: cp.Problem, what: str) -> None:
    """Solve ``problem`` with Clarabel; raise :class:`SolverError` unless the status is optimal."""
    try:
        problem.solve(solver=SOLVER)
    except cp.error.SolverError as exc:
        raise SolverError(f"{what}: solver {SOLVER} failed ({exc}); check the feature expectations") from exc
    if problem.status != cp.OPTIMAL:
        raise SolverError(
            f"{what}: solver {SOLVER} ended with status {problem.status!r}, not optimal; "
            "check the feature expectations for degenerate or extreme values"
        )
