import os
from pathlib import Path

import pytest

# One torch thread per test process (and the processes it starts): the suite runs in two processes on
# two cores (make test: pytest -n 2), and the tests' tiny networks gain nothing from a second thread.
os.environ.setdefault("OMP_NUM_THREADS", "1")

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


@pytest.fixture(scope="session")
def smoke_features(tmp_path_factory) -> Path:
    """configs/smoke.toml run up to mu_E (its scripted expert, demonstrations and features: seconds),
    once per test session. Read it as it is, or work on :func:`own_copy` of it."""
    from irl.cli import main

    run = tmp_path_factory.mktemp("smoke_features") / "run"
    for stage in ("expert", "demos", "features"):
        assert main([stage, "--config", str(CONFIGS / "smoke.toml"), "--run-dir", str(run)]) == 0
    return run


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """The whole pipeline on configs/smoke.toml, once per test session (each xdist worker builds its
    own). Read it as it is; a test that changes it works on :func:`own_copy` of it."""
    from irl.cli import main

    run = tmp_path_factory.mktemp("smoke") / "run"
    assert main(["pipeline", "--config", str(CONFIGS / "smoke.toml"), "--run-dir", str(run)]) == 0
    return run


def own_copy(run: Path, tmp_path: Path) -> Path:
    """A copy of a shared run folder for a test that changes it, so every test passes alone and in any
    order (a --set override is saved into the run's config.toml)."""
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    return copy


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
