"""XLA's C++ log level, which must be set before anything imports JAX (cvxpy does, on import)."""

import os


def quiet_cached_loads() -> None:
    """Keep only XLA's fatal C++ log lines, unless the user set ``TF_CPP_MIN_LOG_LEVEL``.

    XLA:CPU logs an error line for every executable it loads from JAX's persistent compilation cache on
    CPUs whose LLVM tuning flags (``+prefer-no-gather``) it records as machine features
    (jax-ml/jax#38445): over a hundred lines per process on this project's machines, each warning of
    SIGILL, while the executables load and run. XLA's real failures still raise in Python. jaxlib reads
    the level once, when it loads; child processes inherit it.
    """
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
