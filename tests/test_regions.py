"""Goal regions (a goal shift) and the seen / unseen split of evaluation episodes."""

import numpy as np
import pytest

from experts.policies import Scripted
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from features.regions import AllOf, GoalRegion
from irl.config import load_config
from irl.pipeline.evaluate import true_task_scores
from irl.sweep import scores_by_goals
from tests.conftest import CONFIGS


def test_regions_parse_and_contain():
    region = GoalRegion.parse("y >= 0")
    assert region == GoalRegion("y", True, 0.0) and str(region) == "y >= 0"
    goals = np.array([[0.1, 0.05, 0.1], [0.1, -0.05, 0.1]])
    np.testing.assert_array_equal(region.contains(goals), [True, False])
    assert GoalRegion.parse("z <= 0.1")(np.array([0.0, 0.0, 0.05]))
    assert GoalRegion.parse("none") is None
    for bad in ("y > 0", "w >= 0", "y >= ", "y >= 0 and x <= 0"):
        with pytest.raises(ValueError):
            GoalRegion.parse(bad)
    both = AllOf((GoalRegion("x", True, 0.0), GoalRegion("y", False, 0.0)))
    assert both(np.array([0.1, -0.1, 0.1])) and not both(np.array([0.1, 0.1, 0.1]))


def test_demonstrations_draw_only_region_goals_and_evaluation_splits_seen_from_unseen():
    config = load_config(CONFIGS / "reach_shift.toml", ["compute.workers=1"])
    seeds = episode_seeds(Stream.DEMOS, 0, 12)
    with RolloutRunner("PandaReach-v3", 10, goal_ok=config.demo_goal_filter()) as runner:
        demos = runner.run(Scripted(), seeds)
    assert np.all(demos.desired_goal[:, 0, 1] >= 0)
    with RolloutRunner("PandaReach-v3", 10) as runner:
        everywhere = runner.run(Scripted(), episode_seeds(Stream.EVALUATION, 0, 40))
    split = true_task_scores(config, everywhere).goals
    inside = everywhere.desired_goal[:, 0, 1] >= 0
    assert split["seen"].episodes == inside.sum() and split["unseen"].episodes == (~inside).sum()
    assert 0 < inside.sum() < 40
    plain = true_task_scores(load_config(CONFIGS / "reach.toml"), everywhere)
    assert plain.goals == {}  # no region
    # over seeds, each side is a policy of its own: the sweep reads the shift on the unseen goals
    styled = load_config(CONFIGS / "reach_avoid_shift.toml", ["compute.workers=1"])
    entry = true_task_scores(styled, everywhere)
    scores = scores_by_goals("bc", entry)
    assert list(scores) == ["bc", "bc (seen goals)", "bc (unseen goals)"]
    for part in ("seen", "unseen"):
        side = entry.goals[part]
        assert scores[f"bc ({part} goals)"] == {
            "success_rate": side.success_rate,
            "violation_rate": side.violation_rate,
            "reached_and_kept_rate": side.reached_and_kept_rate,
        }
    assert list(scores_by_goals("bc", plain)) == ["bc"]


def test_nearest_demonstration_replay_plays_back_the_nearest_goals_actions(tmp_path):
    """On a demonstration's own reset seed the replay is that demonstration again (the simulator is
    deterministic); elsewhere it plays the actions of the demonstration whose goal is nearest."""
    from experts.demos import save_demos
    from experts.policies import NearestDemo, NearestDemoReplay

    with RolloutRunner("PandaReach-v3", 10, n_envs=3) as runner:
        demos = runner.run(Scripted(), episode_seeds(Stream.DEMOS, 0, 5))
        path = tmp_path / "demos.npz"
        save_demos(path, demos, env_id="PandaReach-v3", seed=0)
        again = runner.run(NearestDemo(path, "PandaReach-v3", 10), demos.seeds)
        np.testing.assert_allclose(again.action, demos.action, atol=1e-6)
        np.testing.assert_allclose(again.achieved_goal, demos.achieved_goal, atol=1e-5)
    goals, actions = demos.desired_goal[:, 0], demos.action
    replay = NearestDemoReplay(goals, actions)
    obs = {"desired_goal": goals[[3, 1]] + 0.001}
    for t in range(10):  # one episode: the same two demonstrations all along
        np.testing.assert_array_equal(replay(obs), actions[[3, 1], t])
    np.testing.assert_array_equal(replay({"desired_goal": goals[[0, 0]]}), actions[[0, 0], 0])  # the next
