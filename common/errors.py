"""The exception types the CLI turns into a one-line message and exit code 2."""


class UserError(Exception):
    """A mistake the user can fix: bad input, bad config, a missing earlier stage, a solver failure.

    The message says what is wrong and what to do; the CLI prints it on one line and exits with 2.
    """


class SolverError(UserError):
    """A convex program did not reach an optimal status."""


class NumericalError(UserError):
    """Non-finite numbers where the maths needs finite ones: a diverged apprentice or a NaN weight."""
