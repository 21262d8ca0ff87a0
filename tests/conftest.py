from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

#: The smallest real TD3/DDPG + HER learner settings (AgentSettings keywords, without ``algo``).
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


@pytest.fixture
def smoke_config() -> Path:
    return CONFIGS / "smoke.toml"


@pytest.fixture
def write_config(tmp_path):
    """Write a config file from TOML text; returns its path."""

    def write(text: str, name: str = "cfg.toml") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write


@pytest.fixture
def true_reward_calls(monkeypatch):
    """Every base env records calls of its own compute_reward (the task reward) into the list returned."""
    import numpy as np

    import experts.envs

    calls = []
    make_base_env = experts.envs.make_base_env

    def instrumented(env_id):
        env = make_base_env(env_id)
        env.compute_reward = lambda *args, **kwargs: calls.append(1) or np.zeros(1)
        return env

    monkeypatch.setattr(experts.envs, "make_base_env", instrumented)
    return calls


def sampled_rewards(model):
    """Rewards of 256 transitions sampled from ``model``'s HER buffer (most relabelled), with the achieved
    and desired goals of the states they were given for."""
    batch = model.replay_buffer.sample(256)
    next_obs = {k: v.numpy() for k, v in batch.next_observations.items()}
    return batch.rewards.numpy().ravel(), next_obs["achieved_goal"], next_obs["desired_goal"]
