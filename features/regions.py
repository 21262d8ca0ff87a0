"""Goal regions: the part of the workspace the demonstrations' goals are drawn from (a goal shift).

``[demos] goal_region = "y >= 0"`` keeps demonstrations to goals with y >= 0; policies are then scored on
the whole workspace, goals inside the region ("seen") and outside ("unseen") apart.
"""

import re
from dataclasses import dataclass

import numpy as np

AXES = ("x", "y", "z")
_SYNTAX = re.compile(r"^\s*([xyz])\s*(>=|<=)\s*([-+]?\d*\.?\d+)\s*$")


@dataclass(frozen=True)
class GoalRegion:
    """Goals whose coordinate ``axis`` is >= (or <=) ``bound``, metres; picklable for worker processes."""

    axis: str
    at_least: bool
    bound: float

    @classmethod
    def parse(cls, text: str) -> "GoalRegion | None":
        """``"none"`` (every goal), or ``"<x|y|z> >= <metres>"`` or ``<=``; anything else is a ValueError."""
        if text.strip() == "none":
            return None
        match = _SYNTAX.match(text)
        if match is None:
            raise ValueError(f"goal region {text!r} is not 'none' or like 'y >= 0'")
        axis, op, bound = match.groups()
        return cls(axis, op == ">=", float(bound))

    def __str__(self) -> str:
        return f"{self.axis} {'>=' if self.at_least else '<='} {self.bound:g}"

    def contains(self, goals: np.ndarray) -> np.ndarray:
        """Whether each goal of ``goals`` (..., 3) lies in the region, shape (...)."""
        value = np.asarray(goals)[..., AXES.index(self.axis)]
        return value >= self.bound if self.at_least else value <= self.bound

    def __call__(self, goal: np.ndarray) -> bool:
        return bool(self.contains(goal))


@dataclass(frozen=True)
class AllOf:
    """A goal filter accepting what every one of ``filters`` accepts (e.g. a style's and a region)."""

    filters: tuple

    def __call__(self, goal: np.ndarray) -> bool:
        return all(bool(f(goal)) for f in self.filters)
