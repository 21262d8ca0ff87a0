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
