"""Tiny real SB3 training runs on the real env, and proof the apprentice never sees the true reward."""

import numpy as np
import pytest
import torch

from common.errors import UserError
from experts.envs import EnvSettings
from experts.policies import SB3Policy
from experts.seeding import Stream
from experts.training import AgentSettings, EarlyStop, PeriodicCheck, load_model, save_model, train
from features import get_feature_map
from tests.conftest import TINY, sampled_rewards


@pytest.mark.parametrize(("algo", "noise"), [("td3", "gaussian"), ("ddpg", "ornstein-uhlenbeck")])
def test_tiny_training_runs_saves_and_loads(tmp_path, algo, noise):
    settings = AgentSettings(algo=algo, **{**TINY, "noise": noise})
    model, metrics = train(
        settings, EnvSettings("PandaReach-v3", 50, Stream.EXPERT_TRAIN, 0), progress_bar=False
    )
    assert metrics["timesteps"] == 150 and model.num_timesteps == 150
    path = tmp_path / "model.zip"
    save_model(model, path)
    policy = SB3Policy.load(path)
    obs = {
        "observation": np.zeros((2, 6), np.float32),
        "achieved_goal": np.zeros((2, 3), np.float32),
        "desired_goal": np.ones((2, 3), np.float32) * 0.1,
    }
    np.testing.assert_allclose(policy(obs), SB3Policy(model)(obs), atol=1e-6)


def test_apprentice_never_sees_the_true_reward(true_reward_calls):
    """The env's own compute_reward must never run; every reward the learner samples is w . phi."""
    phi = get_feature_map("reach_rbf")
    w = np.array([-1.0, 0.3, -0.2, 0.5])
    settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 250})
    model, _ = train(
        settings,
        EnvSettings(
            "PandaReach-v3", 50, Stream.APPRENTICE_TRAIN, 0, reward_fn=lambda ag, dg: phi(ag, dg) @ w
        ),
        progress_bar=False,
    )
    assert true_reward_calls == []
    rewards, achieved, desired = sampled_rewards(model)  # HER relabels most of these goals
    np.testing.assert_allclose(rewards, phi(achieved, desired) @ w, atol=1e-5)
    assert not np.all(np.isin(rewards, [-1.0, 0.0]))  # not the sparse task reward


def _apprentice(settings, w=None, seed=0, **options):
    """Train on w . phi of reach_rbf (w all ones unless given)."""
    phi, w = get_feature_map("reach_rbf"), np.ones(4) if w is None else w
    return train(
        settings,
        EnvSettings(
            "PandaReach-v3", 50, Stream.APPRENTICE_TRAIN, seed, reward_fn=lambda ag, dg: phi(ag, dg) @ w
        ),
        progress_bar=False,
        **options,
    )


def _train_with(early_stop, timesteps=300):
    return _apprentice(AgentSettings(algo="td3", **{**TINY, "timesteps": timesteps}), early_stop=early_stop)


def test_early_stop_ends_training_on_the_first_accepted_window_of_whole_episodes():
    windows = []

    def accept_second_window(achieved, desired):
        windows.append((achieved, desired))
        return len(windows) == 2

    model, metrics = _train_with(EarlyStop(episodes=2, is_good=accept_second_window))
    assert metrics["stopped_early"] and metrics["timesteps"] == model.num_timesteps == 150
    assert metrics["budget_timesteps"] == 300
    first, second = windows
    assert first[0].shape == first[1].shape == (2, 51, 3)  # s_0 .. s_T of each episode
    np.testing.assert_array_equal(first[0][1], second[0][0])  # the window slides one episode
    assert np.all(first[1] == first[1][:, :1])  # one goal per episode
    assert not np.allclose(first[1][0, 0], first[1][1, 0])  # and a fresh goal each episode
    assert (
        np.linalg.norm(np.diff(first[0][0], axis=0), axis=1).max() < 0.087
    )  # a continuous path: <= 5 cm per axis a step


def test_early_stop_that_never_accepts_trains_the_full_budget():
    _, metrics = _train_with(EarlyStop(episodes=3, is_good=lambda ag, dg: False))
    assert not metrics["stopped_early"] and metrics["timesteps"] == 300


def test_a_periodic_check_scores_every_so_many_steps_and_ends_training_at_its_target():
    scored = []

    def score(model):
        scored.append(model.num_timesteps)
        return 0.5 if len(scored) < 3 else 1.0

    settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 300})
    check = PeriodicCheck(60, score, 1.0)
    expert_env = EnvSettings("PandaReach-v3", 50, Stream.EXPERT_TRAIN, 0)
    _, metrics = train(settings, expert_env, check=check)
    assert scored == [60, 120, 180] and metrics["timesteps"] == 180 and metrics["stopped_early"]
    assert [c["score"] for c in metrics["checks"]] == [0.5, 0.5, 1.0]
    _, metrics = train(settings, expert_env, check=PeriodicCheck(100, lambda m: 0.0, 1.0))
    assert metrics["timesteps"] == 300 and not metrics["stopped_early"]  # the budget is the cap
    assert [c["timesteps"] for c in metrics["checks"]] == [100, 200, 300]


def test_a_check_that_loads_the_model_in_this_process_leaves_what_it_learns_unchanged(tmp_path):
    """With one rollout worker a check loads the saved model in the learner's own process, with more in
    the workers: SB3's load reseeds the global generators that HER and TD3 draw from, so the load must
    not reach them, or ``[compute] workers`` would change the expert."""
    settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 300})
    expert_env = EnvSettings("PandaReach-v3", 50, Stream.EXPERT_TRAIN, 0)
    path = tmp_path / "check.zip"

    def trained_with(act):
        def score(model):
            save_model(model, path)
            if act:
                SB3Policy.load(path)  # as a check's rollouts in this process do
            return 0.0

        model, _ = train(settings, expert_env, check=PeriodicCheck(120, score, 1.0))
        return [p.detach().clone() for p in model.policy.parameters()]

    for loaded, only_saved in zip(trained_with(True), trained_with(False), strict=True):
        torch.testing.assert_close(loaded, only_saved, rtol=0, atol=0)


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_the_lean_policy_call_acts_exactly_as_sb3_predict(algo):
    from experts.training import build_model, training_env

    env = training_env(EnvSettings("PandaReach-v3", 50, Stream.APPRENTICE_TRAIN, 0))
    model = build_model(AgentSettings(algo=algo, **TINY), env, seed=0)
    rng = np.random.default_rng(0)
    obs = {
        key: rng.normal(size=(8, dim)).astype(np.float32)
        for key, dim in (("observation", 6), ("achieved_goal", 3), ("desired_goal", 3))
    }
    np.testing.assert_array_equal(SB3Policy(model)(obs), model.predict(obs, deterministic=True)[0])


def test_replayed_episodes_start_the_buffer_with_rewards_under_the_learned_reward(tmp_path):
    from experts.episodes import load_episodes, save_episodes
    from experts.policies import Random
    from experts.rollouts import RolloutRunner

    with RolloutRunner("PandaReach-v3", 50, n_envs=4) as runner:
        episodes = runner.run(Random((0,)), np.arange(4))
    save_episodes(tmp_path / "episodes.npz", episodes)
    replay = load_episodes(tmp_path / "episodes.npz", fix="")
    np.testing.assert_array_equal(replay.action, episodes.action)
    phi, w = get_feature_map("reach_rbf"), np.array([0.5, -0.2, 0.3, 0.1])
    settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 10, "learning_starts": 150})
    model, metrics = _apprentice(settings, w, replay=replay)
    assert metrics["reused_transitions"] == 200 and model.learning_starts == 0  # 150 - 200, floored
    buffer = model.replay_buffer
    np.testing.assert_allclose(buffer.observations["achieved_goal"][:50, 0], episodes.achieved_goal[0, :-1])
    np.testing.assert_allclose(
        buffer.next_observations["achieved_goal"][:50, 0], episodes.achieved_goal[0, 1:]
    )
    expected = phi(episodes.achieved_goal[0, 1:], episodes.desired_goal[0, 1:]) @ w
    np.testing.assert_allclose(buffer.rewards[:50, 0], expected, atol=1e-5)
    assert buffer.pos == 210  # the replayed transitions, then the learner's own 10
    save_model(model, tmp_path / "model.zip")
    warm, _ = _apprentice(settings, w, seed=1, init_from=tmp_path / "model.zip")
    assert warm.learning_starts == 150  # the warm start's empty buffer must not inherit the 0


def test_a_damaged_episodes_file_is_a_user_error(tmp_path):
    from experts.episodes import load_episodes

    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(UserError, match="cannot be read .*; rerun it"):
        load_episodes(tmp_path / "bad.npz", fix="rerun it")


def test_loading_a_bad_model_file_is_a_user_error(tmp_path):
    path = tmp_path / "model.zip"
    path.write_bytes(b"not a zip")
    with pytest.raises(UserError, match="cannot be loaded"):
        load_model(path)
    with pytest.raises(UserError, match="does not exist"):
        load_model(tmp_path / "missing.zip")


def test_a_warm_start_takes_its_settings_from_the_config_and_acts_with_its_policy_at_once(tmp_path):
    first, _ = _apprentice(AgentSettings(algo="td3", **TINY))
    save_model(first, tmp_path / "first.zip")
    # learning_starts > timesteps: no update happens, so the networks stay those it started from.
    changed = {"timesteps": 50, "learning_starts": 100, "learning_rate": 5e-4, "batch_size": 16, "tau": 0.02}
    settings = AgentSettings(algo="td3", **{**TINY, **changed, "noise": "none"})
    warm, metrics = _apprentice(settings, seed=1, init_from=tmp_path / "first.zip")
    assert (warm.learning_rate, warm.batch_size, warm.tau, warm.action_noise) == (5e-4, 16, 0.02, None)
    assert warm.actor.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    saved = first.policy.state_dict()
    for name, tensor in warm.policy.state_dict().items():
        assert torch.equal(tensor, saved[name]), name
    # Before learning_starts it acted with the policy it started from, not uniformly at random.
    buffer = warm.replay_buffer
    obs = {k: buffer.observations[k][:50, 0] for k in ("observation", "achieved_goal", "desired_goal")}
    np.testing.assert_allclose(buffer.actions[:50, 0], first.predict(obs, deterministic=True)[0], atol=1e-5)
    assert metrics["timesteps"] == 50


def test_a_from_scratch_learner_still_explores_uniformly_before_learning_starts():
    settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 50, "learning_starts": 100, "noise": "none"})
    model, _ = _apprentice(settings)
    buffer = model.replay_buffer
    obs = {k: buffer.observations[k][:50, 0] for k in ("observation", "achieved_goal", "desired_goal")}
    policy_actions = model.predict(obs, deterministic=True)[0]
    assert np.abs(buffer.actions[:50, 0] - policy_actions).max() > 0.5


def test_the_projects_policy_and_optimiser_train_exactly_as_sb3s_stock_ones():
    """No train/eval switching and foreach Adam save time and change no number."""
    from stable_baselines3 import TD3, HerReplayBuffer

    from experts.training import _action_noise, build_model, training_env

    settings = AgentSettings(algo="td3", **TINY)

    def stock(env):
        return TD3(
            "MultiInputPolicy",
            env,
            learning_rate=settings.learning_rate,
            buffer_size=settings.buffer_size,
            learning_starts=settings.learning_starts,
            batch_size=settings.batch_size,
            tau=settings.tau,
            gamma=settings.gamma,
            action_noise=_action_noise(settings, env.action_space),
            replay_buffer_class=HerReplayBuffer,
            replay_buffer_kwargs={"n_sampled_goal": settings.her_k, "goal_selection_strategy": "future"},
            policy_kwargs={"net_arch": list(settings.net_arch)},
            seed=3,
            device="cpu",
        )

    trained = []
    for build in (lambda env: build_model(settings, env, seed=3), stock):
        model = build(training_env(EnvSettings("PandaReach-v3", 20, Stream.APPRENTICE_TRAIN, 0)))
        model.learn(total_timesteps=settings.timesteps)  # one after the other: both draw noise from numpy
        trained.append(model)
    ours, theirs = trained
    assert not {type(m).__name__ for m in ours.policy.modules()} & {"Dropout", "BatchNorm1d", "LayerNorm"}
    assert ours.actor.optimizer.defaults["foreach"] and not theirs.actor.optimizer.defaults["foreach"]
    for a, b in zip(ours.policy.parameters(), theirs.policy.parameters(), strict=True):
        assert torch.equal(a, b)


SBX = {**TINY, "backend": "sbx"}


def _sbx_actions(model):
    obs = {
        "observation": np.linspace(-0.1, 0.1, 12, dtype=np.float32).reshape(2, 6),
        "achieved_goal": np.zeros((2, 3), np.float32),
        "desired_goal": np.full((2, 3), 0.1, np.float32),
    }
    return SB3Policy(model)(obs)


def test_an_sbx_learner_gives_the_same_numbers_for_the_same_seed_and_others_for_another(tmp_path):
    from experts.policies import behaviour_digest

    settings = AgentSettings(algo="td3", **{**SBX, "timesteps": 200, "train_freq": 4})
    runs = [_apprentice(settings, seed=seed) for seed in (0, 0, 1)]
    for name, (model, _) in zip("abc", runs, strict=True):
        save_model(model, tmp_path / f"{name}.zip")
    (a, metrics), (b, _), (c, _) = runs
    assert metrics["learner"] == "sbx td3 + HER, 4 gradient steps every 4 env steps"
    assert metrics["timesteps"] == 200 and a._n_updates == 4 * ((200 - 100) // 4)  # batched, as many
    np.testing.assert_array_equal(_sbx_actions(a), _sbx_actions(b))
    assert np.abs(_sbx_actions(a) - _sbx_actions(c)).max() > 1e-4
    digests = [behaviour_digest(tmp_path / f"{name}.zip") for name in "abc"]
    assert digests[0] == digests[1] != digests[2] and None not in digests


def test_sbx_td3_chooses_its_training_actions_in_numpy_as_its_jitted_actor_does_after_every_update():
    from sbx.common.policies import BaseJaxPolicy

    model, _ = _apprentice(AgentSettings(algo="td3", **{**SBX, "timesteps": 200, "train_freq": 4}))
    batch = {
        "observation": np.linspace(-0.3, 0.3, 18, dtype=np.float32).reshape(3, 6),
        "achieved_goal": np.zeros((3, 3), np.float32),
        "desired_goal": np.full((3, 3), 0.1, np.float32),
    }
    one = {key: value[1] for key, value in batch.items()}
    before = model.predict(batch)[0]
    np.testing.assert_allclose(before, BaseJaxPolicy.predict(model.policy, batch)[0], atol=1e-6)
    assert model.predict(one)[0].shape == model.action_space.shape
    model.train(gradient_steps=20, batch_size=model.batch_size)  # new weights: the numpy copy follows
    after = model.predict(batch)[0]
    np.testing.assert_allclose(after, BaseJaxPolicy.predict(model.policy, batch)[0], atol=1e-6)
    np.testing.assert_allclose(model.predict(one)[0], after[1], atol=1e-6)
    assert np.abs(after - before).max() > 1e-4


@pytest.mark.parametrize(
    ("train_freq", "gradient_steps", "named"),
    [(4, 8, "8 gradient steps every 4 env steps"), (1, 2, "2 gradient steps every env step")],
)
def test_gradient_steps_set_the_updates_per_env_step(train_freq, gradient_steps, named):
    settings = AgentSettings(
        algo="td3", **{**SBX, "timesteps": 200, "train_freq": train_freq, "gradient_steps": gradient_steps}
    )
    model, metrics = _apprentice(settings)
    assert metrics["learner"] == f"sbx td3 + HER, {named}"
    assert model._n_updates == gradient_steps * ((200 - 100) // train_freq)  # twice the updates per env step


def test_an_sbx_warm_start_copies_the_networks_and_refuses_other_shapes_or_backends(tmp_path):
    first, _ = _apprentice(AgentSettings(algo="td3", **SBX))
    save_model(first, tmp_path / "first.zip")
    # learning_starts > timesteps: no update happens, so the networks stay those it started from.
    settings = AgentSettings(algo="td3", **{**SBX, "timesteps": 50, "learning_starts": 100})
    warm, _ = _apprentice(settings, seed=1, init_from=tmp_path / "first.zip")
    np.testing.assert_array_equal(_sbx_actions(warm), _sbx_actions(first))
    assert not warm.random_warmup
    wider = AgentSettings(algo="td3", **{**SBX, "timesteps": 50, "learning_starts": 100, "net_arch": (8,)})
    with pytest.raises(UserError, match=r"has other networks .* than \[apprentice\] asks for"):
        _apprentice(wider, init_from=tmp_path / "first.zip")
    torch_settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 50, "learning_starts": 100})
    with pytest.raises(UserError, match=r"has networks of another backend \(sbx, where sb3 is built\) than"):
        _apprentice(torch_settings, init_from=tmp_path / "first.zip")


@pytest.mark.slow  # 15 s of worker start-up; test_envs checks workers with an SB3 model
def test_an_sbx_model_acts_the_same_in_rollout_workers_as_in_this_process(tmp_path):
    from experts.policies import Saved
    from experts.rollouts import RolloutRunner

    model, _ = _apprentice(AgentSettings(algo="sac", **SBX))
    save_model(model, tmp_path / "model.zip")
    seeds = np.arange(4)
    with (
        RolloutRunner("PandaReach-v3", 10, workers=1) as here,
        RolloutRunner("PandaReach-v3", 10, workers=2) as apart,
    ):
        ours, theirs = (runner.run(Saved(tmp_path / "model.zip"), seeds) for runner in (here, apart))
    np.testing.assert_allclose(ours.action, theirs.action, atol=1e-6)
    first = {k: getattr(ours, k)[:, 0] for k in ("observation", "achieved_goal", "desired_goal")}
    np.testing.assert_allclose(ours.action[:, 0], model.predict(first, deterministic=True)[0], atol=1e-6)


@pytest.mark.parametrize(("given", "kept"), [(None, "3"), ("0", "0")])
def test_xla_keeps_only_fatal_log_lines_unless_the_user_chose_a_level(given, kept):
    import os
    import subprocess
    import sys

    env = {key: value for key, value in os.environ.items() if key != "TF_CPP_MIN_LOG_LEVEL"}
    env |= {"TF_CPP_MIN_LOG_LEVEL": given} if given else {}
    # cvxpy imports JAX, whose jaxlib reads the level once, when it loads: it must be set before that.
    code = (
        "import irl.maths.mixture, os, sys; print('jax' in sys.modules, os.environ['TF_CPP_MIN_LOG_LEVEL'])"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", kept]
