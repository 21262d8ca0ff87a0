"""The exception types the CLI turns into a one-line message and exit code 2."""


class UserError(Exception):
    """A mistake the user can fix: bad input, bad config, a missing earlier stage, a solver failure.

    The message says what is wrong and what to do; the CLI prints it on one line and exits with 2.
    """


class SolverError(UserError):
    """A convex program did not reach an optimal status."""


class NumericalError(UserError):
    """Non-finite numbers where the maths needs finite ones: a diverged apprentice or a NaN weight."""


def first_line(exc: BaseException) -> str:
    """An exception's message cut to its first line (its type's name where it has none), for a one-line
    error that wraps what a library raised."""
    lines = str(exc).splitlines()
    return lines[0] if lines else type(exc).__name__
