"""Tiny real SB3 training runs on the real env, and proof the apprentice never sees the true reward."""

import numpy as np
import pytest

import experts.envs
from experts.policies import SB3Policy
from experts.seeding import Stream
from experts.training import AgentSettings, load_model, save_model, train
from features import get_feature_map
from irl.errors import UserError

TINY = dict(
    timesteps=150,
    learning_rate=1e-3,
    batch_size=32,
    tau=0.05,
    gamma=0.95,
    net_arch=(16,),
    buffer_size=1000,
    learning_starts=100,
    her_strategy="future",
    her_k=4,
    noise="gaussian",
    noise_sigma=0.1,
)


@pytest.mark.parametrize(("algo", "noise"), [("td3", "gaussian"), ("ddpg", "ornstein-uhlenbeck")])
def test_tiny_training_runs_saves_and_loads(tmp_path, algo, noise):
    settings = AgentSettings(algo=algo, **{**TINY, "noise": noise})
    model, metrics = train(
        settings, "PandaReach-v3", 50, seed=0, stream=Stream.EXPERT_TRAIN, progress_bar=False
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


def test_apprentice_never_sees_the_true_reward(monkeypatch):
    """The env's own compute_reward must never run; every reward the learner samples is w . phi."""
    phi = get_feature_map("reach_rbf")
    w = np.array([-1.0, 0.3, -0.2, 0.5])
    true_calls = []
    make_base_env = experts.envs.make_base_env

    def instrumented(env_id):
        env = make_base_env(env_id)
        env.compute_reward = lambda *args, **kwargs: true_calls.append(1) or np.zeros(1)
        return env

    monkeypatch.setattr(experts.envs, "make_base_env", instrumented)
    settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 250})
    model, _ = train(
        settings,
        "PandaReach-v3",
        50,
        seed=0,
        stream=Stream.APPRENTICE_TRAIN,
        reward_fn=lambda ag, dg: phi(ag, dg) @ w,
        progress_bar=False,
    )
    assert true_calls == []
    batch = model.replay_buffer.sample(256)  # HER relabels most of these goals
    next_obs = {k: v.numpy() for k, v in batch.next_observations.items()}
    expected = phi(next_obs["achieved_goal"], next_obs["desired_goal"]) @ w
    np.testing.assert_allclose(batch.rewards.numpy().ravel(), expected, atol=1e-5)
    assert not np.all(np.isin(batch.rewards.numpy(), [-1.0, 0.0]))  # not the sparse task reward


def test_loading_a_bad_model_file_is_a_user_error(tmp_path):
    path = tmp_path / "model.zip"
    path.write_bytes(b"not a zip")
    with pytest.raises(UserError, match="cannot be loaded"):
        load_model(path)
    with pytest.raises(UserError, match="does not exist"):
        load_model(tmp_path / "missing.zip")
