import numpy as np
import pytest

from common.errors import UserError
from experts.envs import TRUE_REWARD, EnvSettings, make_env
from experts.policies import Random, Saved, Scripted, ScriptedReacher
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds, stream_of


def _goals(env, resets, seed=None):
    goals = [env.reset(seed=seed)[0]["desired_goal"]]
    goals += [env.reset()[0]["desired_goal"] for _ in range(resets - 1)]
    return np.array(goals)


def test_reaching_the_goal_never_ends_the_episode():
    env = make_env(EnvSettings("PandaReach-v3", 50, Stream.EVALUATION, 0))
    obs, _ = env.reset(seed=3)
    policy = ScriptedReacher()
    flags, successes = [], []
    for _ in range(50):
        action = policy({k: v[None] for k, v in obs.items()})[0]
        obs, reward, terminated, truncated, info = env.step(action)
        flags.append((terminated, truncated))
        successes.append(info["is_success"])
        assert reward == info[TRUE_REWARD]
    assert any(successes[:10]), "the scripted expert should reach the goal early"
    assert flags[:-1] == [(False, False)] * 49 and flags[-1] == (False, True)
    env.close()


def test_same_seed_same_goals_on_every_reset_and_other_seeds_differ():
    def goals(seed):
        env = make_env(EnvSettings("PandaReach-v3", 50, Stream.APPRENTICE_TRAIN, seed))
        out = _goals(env, 5)
        env.close()
        return out

    a, b, c = goals(1), goals(1), goals(2)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert len({tuple(g) for g in a}) == 5  # every reset draws a new goal


def test_episode_seeds_are_reproducible_and_streams_disjoint():
    demos = episode_seeds(Stream.DEMOS, 0, 100)
    np.testing.assert_array_equal(demos, episode_seeds(Stream.DEMOS, 0, 100))
    evaluation = episode_seeds(Stream.EVALUATION, 0, 100)
    assert {stream_of(s) for s in demos} == {Stream.DEMOS}
    assert {stream_of(s) for s in evaluation} == {Stream.EVALUATION}
    assert not set(demos) & set(evaluation)


def test_rollouts_have_fixed_shapes_and_reproduce():
    seeds = episode_seeds(Stream.DEMOS, 0, 5)
    with RolloutRunner("PandaReach-v3", horizon=20, n_envs=3) as runner:
        a, b = runner.run(Scripted(), seeds), runner.run(Scripted(), seeds)
    assert a.achieved_goal.shape == (5, 21, 3) and a.action.shape == (5, 20, 3) and a.success.shape == (5, 20)
    np.testing.assert_array_equal(a.desired_goal, b.desired_goal)
    np.testing.assert_allclose(a.achieved_goal, b.achieved_goal)
    assert a.final_success.all()


def test_worker_processes_give_the_same_episodes(tmp_path):
    """Chunks run in other processes, yet the result depends only on seeds and policy."""
    from experts.training import AgentSettings, build_model, save_model, training_env

    settings = AgentSettings("td3", 1, 1e-3, 8, 0.05, 0.95, (8,), 100, 10, "future", 2, "none", 0.0)
    model = build_model(
        settings, training_env(EnvSettings("PandaReach-v3", 10, Stream.APPRENTICE_TRAIN, 0)), seed=0
    )
    save_model(model, tmp_path / "model.zip")
    seeds = episode_seeds(Stream.EVALUATION, 0, 7)
    for spec in (Random((0, 1)), Saved(tmp_path / "model.zip")):
        with RolloutRunner("PandaReach-v3", 10, n_envs=2) as serial:
            one = serial.run(spec, seeds)
        with RolloutRunner("PandaReach-v3", 10, n_envs=2, workers=2) as parallel:
            two = parallel.run(spec, seeds)
        np.testing.assert_array_equal(one.seeds, two.seeds)
        np.testing.assert_allclose(one.action, two.action)
        np.testing.assert_allclose(one.achieved_goal, two.achieved_goal)


def test_unknown_env_id_is_a_user_error():
    with pytest.raises(UserError, match="unknown env id"):
        make_env(EnvSettings("PandaFly-v9", 50, Stream.EVALUATION, 0))


def test_env_steps_are_counted_in_this_process_and_in_rollout_workers():
    from experts.envs import env_steps

    seeds = episode_seeds(Stream.EVALUATION, 0, 5)
    for workers in (1, 2):
        with RolloutRunner("PandaReach-v3", 10, n_envs=2, workers=workers) as runner:
            before = env_steps()
            runner.run(Scripted(), seeds)
            assert env_steps() - before == 5 * 10
