"""Named feature maps of the goal-relative state.

phi depends only on (achieved_goal, desired_goal) because that is all HER hands to ``compute_reward``
when it relabels goals. Every component is bounded in [0, 1] and expressed relative to the goal: raw
coordinates cannot say "near the goal". The success indicator at the task's threshold is always the
first component, so the true sparse reward ``-(d >= threshold)`` equals ``phi[..., 0] - 1`` and the
IRL problem is realisable.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from features.styles import Style, StyleGeometry

#: panda-gym's Reach success threshold (``task.distance_threshold``), in metres.
REACH_THRESHOLD = 0.05

#: The envs whose achieved goal is the end-effector position, the one thing every map here reads (with
#: the goal); in PandaPush, PandaSlide, PandaPickAndPlace the achieved goal is an object's position.
READABLE_ENVS = ("PandaReach-v3", "PandaReachDense-v3", "PandaReachJoints-v3", "PandaReachJointsDense-v3")


class UnknownFeatureMapError(KeyError):
    """Raised for a feature-map name that is not in the registry."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class FeatureMap:
    """A feature map and the names of its components.

    Attributes:
        name: registry name, stored with every artifact computed with this map.
        component_names: one label per component, for reports; length k.
        fn: maps achieved and desired goals of shape (..., 3) to features of shape (..., k).
    """

    name: str
    component_names: tuple[str, ...]
    fn: Callable[[np.ndarray, np.ndarray], np.ndarray]

    @property
    def dim(self) -> int:
        return len(self.component_names)

    def __call__(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        achieved_goal = np.asarray(achieved_goal, dtype=np.float64)
        desired_goal = np.asarray(desired_goal, dtype=np.float64)
        if achieved_goal.shape != desired_goal.shape or achieved_goal.shape[-1:] != (3,):
            raise ValueError(
                f"feature map {self.name!r} needs goals of equal shape (..., 3), "
                f"got {achieved_goal.shape} and {desired_goal.shape}"
            )
        return self.fn(achieved_goal, desired_goal)


def _rbf_map(threshold: float, scales: tuple[float, ...], axis_scale: float | None) -> Callable:
    def phi(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        offset = achieved_goal - desired_goal
        distance = np.linalg.norm(offset, axis=-1, keepdims=True)
        parts = [(distance < threshold).astype(np.float64)]
        parts += [np.exp(-0.5 * (distance / s) ** 2) for s in scales]
        if axis_scale is not None:
            parts.append(0.5 + 0.5 * np.tanh(offset / axis_scale))
        return np.concatenate(parts, axis=-1)

    return phi


def _reach_rbf() -> FeatureMap:
    scales = (0.05, 0.1, 0.2)
    return FeatureMap(
        name="reach_rbf",
        component_names=("success", *(f"rbf_{s * 100:g}cm" for s in scales)),
        fn=_rbf_map(REACH_THRESHOLD, scales, axis_scale=None),
    )


def _reach_rbf_axes() -> FeatureMap:
    scales = (0.05, 0.1, 0.2)
    return FeatureMap(
        name="reach_rbf_axes",
        component_names=("success", *(f"rbf_{s * 100:g}cm" for s in scales), "dx", "dy", "dz"),
        fn=_rbf_map(REACH_THRESHOLD, scales, axis_scale=0.1),
    )


def _reach_style(style_name: str) -> Callable[[StyleGeometry], FeatureMap]:
    """The success indicator plus one style feature: the task's sparse reward and the style cost both lie
    in its span, so the style's true reward r* is realisable.

    No distance RBFs: a style expert is slower than a plain reacher (a detour, a late descent), and with
    RBFs the max-margin step separates it from a plain reacher by "near the goal but not at it", a w
    whose apprentices stop reaching. With only success and the style, the margin has to come from the
    style (measured in docs/results.md).
    """

    def build(geometry: StyleGeometry) -> FeatureMap:
        style = Style(style_name, geometry)

        def phi(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
            distance = np.linalg.norm(achieved_goal - desired_goal, axis=-1, keepdims=True)
            success = (distance < REACH_THRESHOLD).astype(np.float64)
            return np.concatenate([success, style.feature(achieved_goal, desired_goal)], axis=-1)

        return FeatureMap(f"reach_{style_name}", ("success", style.feature_name), phi)

    return build


#: Every map by name; style maps take the [style] geometry, the others ignore it.
FEATURE_MAPS: dict[str, Callable[[StyleGeometry], FeatureMap]] = {
    "reach_rbf": lambda _geometry: _reach_rbf(),
    "reach_rbf_axes": lambda _geometry: _reach_rbf_axes(),
    "reach_above": _reach_style("above"),
    "reach_avoid": _reach_style("avoid"),
}

#: The style each style map can express (the one its last component measures).
MAP_STYLE = {"reach_above": "above", "reach_avoid": "avoid"}


def get_feature_map(name: str, geometry: StyleGeometry | None = None) -> FeatureMap:
    """Return the registered feature map ``name``; raise :class:`UnknownFeatureMapError` otherwise."""
    try:
        builder = FEATURE_MAPS[name]
    except KeyError:
        raise UnknownFeatureMapError(
            f"unknown feature map {name!r}; choose one of: {', '.join(sorted(FEATURE_MAPS))}"
        ) from None
    return builder(StyleGeometry() if geometry is None else geometry)
