"""The reward heat maps: the values they draw and the episodes they slice through."""

import numpy as np
import pytest

from features import get_feature_map
from features.styles import Style, StyleGeometry
from irl.report.reward_maps import RESOLUTION, plot_reward_map, reward_on_slice, shown_episodes

AVOID = Style("avoid", StyleGeometry(cost=10.0))


def test_a_slice_holds_the_reward_of_each_point_through_the_goal():
    feature_map = get_feature_map("reach_avoid", AVOID.geometry)
    w = AVOID.true_weights(feature_map.dim - 1)[0]  # (1, 0, ..., 0, -cost)
    goal = np.array([-0.12, 0.0, 0.05])
    u, v, r = reward_on_slice(feature_map, w, goal, (0, 2))  # x-z at the goal's y
    assert u.shape == v.shape == (RESOLUTION,) and r.shape == (RESOLUTION, RESOLUTION)
    unit = w / np.linalg.norm(w)
    i, j = np.argmin(np.abs(v - 0.15)), np.argmin(np.abs(u - 0.0))  # the zone's centre (y = 0 here)
    point = np.array([u[j], goal[1], v[i]])
    assert r[i, j] == pytest.approx(feature_map(point, goal) @ unit)
    near_goal = r[np.argmin(np.abs(v - goal[2])), np.argmin(np.abs(u - goal[0]))]
    assert r[i, j] < r.mean() < near_goal  # the zone is the low, the goal the high of w* = (+, ..., -)


def test_with_a_zone_the_shown_goals_are_those_whose_slices_cut_it():
    goals = np.array([[0.1, 0.12, 0.0], [-0.12, 0.01, 0.14], [0.1, -0.1, 0.3], [0.13, -0.02, 0.16]])
    assert shown_episodes(goals, AVOID, count=2) == [1, 3]
    assert shown_episodes(goals, Style("above"), count=2) == [0, 1]
    assert shown_episodes(goals[:1], Style("none")) == [0]


def test_the_figure_is_drawn_for_the_true_and_a_mixed_sign_reward(tmp_path):
    feature_map = get_feature_map("reach_avoid", AVOID.geometry)
    goals = np.array([[-0.12, 0.01, 0.14], [0.13, -0.02, 0.16]])
    start = np.array([0.04, 0.0, 0.2])
    paths = np.linspace(start, goals, 51).transpose(1, 0, 2)  # (E, T + 1, 3)
    for name, w in {
        "true": AVOID.true_weights(feature_map.dim - 1)[0],
        "mixed": -np.ones(feature_map.dim),
    }.items():
        plot_reward_map(feature_map, w, name, (paths, goals), AVOID, tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
