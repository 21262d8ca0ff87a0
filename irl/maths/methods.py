"""The names of the IRL methods, importable without loading a solver."""

from typing import Literal

Method = Literal["max-margin", "projection"]
METHODS: tuple[Method, ...] = ("max-margin", "projection")
