"""Apprenticeship learning via inverse RL (Abbeel & Ng, ICML 2004) on panda-gym's Panda arm.

- :mod:`irl.maths`: max-margin, projection, the mixture QP and the loop (numpy, cvxpy, ``features``);
- :mod:`irl.pipeline`: the run folder, content-based freshness and one module per stage, wiring the
  simulator layer (``experts``) into the maths;
- :mod:`irl.report`: tables and figures (the only user of matplotlib);
- :mod:`irl.cli`, :mod:`irl.config`, :mod:`irl.bench`: the command line, its configuration, benchmarks.

This file imports only :mod:`common.xla_logs` (which sets XLA's log level before cvxpy can load JAX), so
``import irl.config`` costs no solver, simulator or plotting library.
"""

from common.xla_logs import quiet_cached_loads

quiet_cached_loads()
