"""Styles: preferences over where the end-effector is relative to the goal that the task reward does not name.

A style has three parts, all functions of (achieved_goal, desired_goal) so that HER can relabel them:

- a **rule** (``violating``), the yes/no question the style metrics count;
- a bounded **style feature** in [0, 1], a hinge that is 1 wherever the rule is broken and ramps down to
  0 over ``FEATURE_BAND`` on the kept side (a warning band: near-misses count too, and a learner feels
  the zone before it enters), which a style map appends to the success indicator, so that the style's
  true reward ``r* = task reward - cost * feature`` is ``w* . phi + c`` (realisable by construction);
- a **goal filter** (``goal_ok``) that resamples goals for which an expert could not keep the rule.

Geometry (metres, panda-gym's frame; the end-effector starts near (0.04, 0, 0.20), goals are uniform in
x, y in [-0.15, 0.15], z in [0, 0.3]):

- ``above`` (a top-down approach): while the end-effector is more than ``above_radius`` from the goal
  horizontally, it stays at least ``above_margin`` above the goal's height. Goals above
  ``above_goal_z_max`` are resampled: from the start height the rule can then always be kept.
- ``avoid`` (a keep-out zone): the end-effector stays outside a sphere of ``zone_radius`` around
  ``zone_center``. Goals closer than ``zone_radius + zone_goal_clearance`` to the centre are resampled.
"""

from dataclasses import dataclass

import numpy as np

#: Where panda-gym's Panda starts its end-effector (measured: (0.0384, 0.0, 0.1974) after every reset).
EE_START = np.array([0.0384, 0.0, 0.1974])
#: panda-gym Reach's goal box.
GOAL_LOW, GOAL_HIGH = np.array([-0.15, -0.15, 0.0]), np.array([0.15, 0.15, 0.3])
#: Width of the band on the kept side of the rule over which a style feature ramps from 0 to 1.
FEATURE_BAND = 0.03

STYLES = ("none", "above", "avoid")


@dataclass(frozen=True)
class StyleGeometry:
    """The parameters of every style; mirrors the [style] config section."""

    cost: float = 4.0
    above_margin: float = 0.05
    above_radius: float = 0.03
    above_goal_z_max: float = 0.14
    zone_center: tuple[float, float, float] = (0.0, 0.0, 0.15)
    zone_radius: float = 0.05
    zone_goal_clearance: float = 0.04


@dataclass(frozen=True)
class Style:
    """One style with its geometry. ``name == "none"`` keeps every goal and never counts a violation."""

    name: str
    geometry: StyleGeometry = StyleGeometry()

    def __post_init__(self) -> None:
        if self.name not in STYLES:
            raise ValueError(f"unknown style {self.name!r}; choose one of: {', '.join(STYLES)}")

    @property
    def active(self) -> bool:
        return self.name != "none"

    @property
    def feature_name(self) -> str:
        return {"above": "below_cone", "avoid": "in_zone"}[self.name]

    # -- the rule and its feature ------------------------------------------------------------------

    def depth(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """How far the rule is broken, in metres (<= 0 where it is kept), shape (...)."""
        g = self.geometry
        if self.name == "above":
            horizontal = np.linalg.norm(achieved_goal[..., :2] - desired_goal[..., :2], axis=-1)
            below = desired_goal[..., 2] + g.above_margin - achieved_goal[..., 2]
            return np.where(horizontal > g.above_radius, below, -1.0)
        if self.name == "avoid":
            return -self.clearance(achieved_goal)
        return np.full(achieved_goal.shape[:-1], -1.0)

    def violating(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Whether each state breaks the rule, shape (...)."""
        return self.depth(achieved_goal, desired_goal) > 0

    def feature(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """The bounded style feature, shape (..., 1): 1 where the rule is broken, 0 beyond
        ``FEATURE_BAND`` on the kept side, linear in between."""
        depth = self.depth(achieved_goal, desired_goal)
        return np.clip(1.0 + depth / FEATURE_BAND, 0.0, 1.0)[..., None]

    def clearance(self, achieved_goal: np.ndarray) -> np.ndarray:
        """Distance from the zone's surface (negative inside), shape (...); ``avoid`` only."""
        g = self.geometry
        return np.linalg.norm(achieved_goal - np.asarray(g.zone_center), axis=-1) - g.zone_radius

    # -- goals --------------------------------------------------------------------------------------

    def goal_ok(self, goal: np.ndarray) -> np.ndarray:
        """Whether an expert can keep the rule on the way to ``goal`` (shape (..., 3)), shape (...)."""
        g = self.geometry
        goal = np.asarray(goal, dtype=np.float64)
        if self.name == "above":
            return goal[..., 2] <= g.above_goal_z_max
        if self.name == "avoid":
            return self.clearance(goal) >= g.zone_goal_clearance
        return np.ones(goal.shape[:-1], dtype=bool)

    def start_ok(self, start: np.ndarray) -> np.ndarray:
        """Whether the rule holds at an end-effector start ``start`` (shape (..., 3)) for every goal
        :meth:`goal_ok` allows, so an expert can keep it from the first step; shape (...)."""
        g = self.geometry
        start = np.asarray(start, dtype=np.float64)
        if self.name == "above":
            return start[..., 2] >= g.above_goal_z_max + g.above_margin
        if self.name == "avoid":
            return self.clearance(start) >= g.zone_goal_clearance
        return np.ones(start.shape[:-1], dtype=bool)

    def feasibility_problem(self) -> str | None:
        """Why no expert could keep this style, or None. Checked before any training."""
        g = self.geometry
        if not self.active:
            return None
        if self.name == "above" and EE_START[2] < g.above_goal_z_max + g.above_margin:
            top = g.above_goal_z_max + g.above_margin
            return (
                f"style.above_goal_z_max + style.above_margin = {top:.3f} m is above the arm's start height "
                f"{EE_START[2]:.3f} m, so the first step could break the rule; lower one of them"
            )
        if self.name == "avoid" and self.clearance(EE_START) <= 0:
            return (
                f"the arm starts inside the zone (style.zone_center = {list(g.zone_center)}, "
                f"style.zone_radius = {g.zone_radius}); move or shrink it"
            )
        goals = np.random.default_rng(0).uniform(GOAL_LOW, GOAL_HIGH, size=(20_000, 3))
        if self.goal_ok(goals).mean() < 0.01:
            return f"the {self.name} geometry of [style] leaves (almost) no goal of the workspace; relax it"
        return None

    # -- the true reward ------------------------------------------------------------------------------

    def true_weights(self, task_components: int) -> tuple[np.ndarray, float]:
        """(w*, c) with r* = w* . phi + c over a style map: the task's sparse reward (success - 1) minus
        ``cost`` times the style feature. ``task_components`` counts phi's components before it."""
        w = np.zeros(task_components + 1)
        w[0], w[-1] = 1.0, -self.geometry.cost
        return w, -1.0

    def true_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, threshold: float
    ) -> np.ndarray:
        """r* itself, from the geometry alone (what the realisability test compares w* . phi + c with)."""
        distance = np.linalg.norm(achieved_goal - desired_goal, axis=-1)
        task = -(distance >= threshold).astype(np.float64)  # = success feature - 1
        return task - self.geometry.cost * self.feature(achieved_goal, desired_goal)[..., 0]
