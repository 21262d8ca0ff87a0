"""Config field helpers: a field's default, what is allowed, its check and its meaning, in one place."""

from collections.abc import Callable
from dataclasses import field
from typing import Any


def spec(default: Any, allowed: str, check: Callable[[Any], bool], doc: str) -> Any:
    """A config field: its default, a description of what is allowed, the check, and its meaning."""
    meta = {"allowed": allowed, "check": check, "doc": doc}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


def positive_int(default: int, doc: str) -> Any:
    return spec(default, "an integer >= 1", lambda v: v >= 1, doc)


def non_negative(default: float, kind: str, doc: str) -> Any:
    return spec(default, f"{kind} >= 0", lambda v: v >= 0, doc)


def open_unit(default: float, doc: str) -> Any:
    return spec(default, "a number in (0, 1)", lambda v: 0 < v < 1, doc)


def positive(default: float, doc: str) -> Any:
    return spec(default, "a number > 0", lambda v: v > 0, doc)


def choice(default: str, choices: tuple[str, ...], doc: str) -> Any:
    return spec(default, "one of " + ", ".join(choices), lambda v: v in choices, doc)
