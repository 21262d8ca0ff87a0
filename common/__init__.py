"""Basics every layer shares: the user-error types and atomic, content-hashed artifact files.

Depends on numpy only; both ``experts`` (the simulator layer) and ``irl`` build on it.
"""
