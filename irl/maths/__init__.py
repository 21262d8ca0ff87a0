"""The IRL maths of Abbeel & Ng (ICML 2004): weight steps, the mixture QP and the loop over two callables.

Depends on numpy, cvxpy and ``features`` only, so it is tested without a simulator. Import the modules
themselves (``irl.maths.loop``, ``irl.maths.max_margin``, ...); this file imports nothing, so reading
the method names (``irl.maths.methods``) costs no solver.
"""
