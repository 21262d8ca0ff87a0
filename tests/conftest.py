from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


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
