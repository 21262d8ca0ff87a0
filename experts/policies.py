"""Policies as batched, deterministic callables: obs dict of (n, dim) arrays -> actions (n, 3)."""

from pathlib import Path
from typing import Any, Protocol

import numpy as np


class Policy(Protocol):
    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray: ...


class ScriptedReacher:
    """Proportional controller toward the goal: the expert that needs no training.

    panda-gym moves the end-effector target by 5 cm per unit action, so ``gain = 1`` asks for the whole
    remaining offset in one step (clipped to the action box).
    """

    def __init__(self, gain: float = 1.0) -> None:
        self.gain = gain

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        offset = obs["desired_goal"] - obs["achieved_goal"]
        return np.clip(self.gain * offset / 0.05, -1.0, 1.0).astype(np.float32)


class UniformRandom:
    """pi^(0): actions uniform on the action box, from its own generator."""

    def __init__(self, rng: np.random.Generator, action_dim: int = 3) -> None:
        self.rng, self.action_dim = rng, action_dim

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        n = obs["achieved_goal"].shape[0]
        return self.rng.uniform(-1.0, 1.0, size=(n, self.action_dim)).astype(np.float32)


class SB3Policy:
    """A saved SB3 model acting deterministically."""

    def __init__(self, model) -> None:  # noqa: ANN001  (any SB3 off-policy algorithm)
        self.model = model

    @classmethod
    def load(cls, path: Path, like: Any = None) -> "SB3Policy":
        """Load ``path``; with ``like`` (an env) its spaces must match the model's."""
        from experts.training import load_model

        return cls(load_model(path, like))

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        actions, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(actions, dtype=np.float32)
