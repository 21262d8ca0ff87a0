"""The names of the IRL methods, importable without loading a solver."""

from typing import Literal

Method = Literal["max-margin", "projection", "mwal"]
METHODS: tuple[Method, ...] = ("max-margin", "projection", "mwal")

#: Methods whose output is the uniform mixture of their apprentices (the others fit lambda to mu_E).
UNIFORM_MIXTURE: tuple[Method, ...] = ("mwal",)
