"""Policies as batched, deterministic callables: obs dict of (n, dim) arrays -> actions (n, 3)."""

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from common.files import file_digest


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


# Picklable recipes for policies, so worker processes can build their own copy. ``build(chunk)`` is
# called once per chunk of episodes; a random policy draws from a generator seeded by the chunk, so
# results do not depend on how many processes share the work.


@dataclass(frozen=True)
class Scripted:
    gain: float = 1.0

    def build(self, chunk: int, like: Any = None) -> Policy:
        return ScriptedReacher(self.gain)


@dataclass(frozen=True)
class Random:
    seed: tuple[int, ...]

    def build(self, chunk: int, like: Any = None) -> Policy:
        return UniformRandom(np.random.default_rng([*self.seed, chunk]))


@dataclass(frozen=True)
class Saved:
    """A saved SB3 model, checked against the spaces of ``like`` (an env) when built."""

    path: Path

    def build(self, chunk: int, like: Any = None) -> Policy:
        # Keyed by content: a model file rewritten within one mtime tick, or copied over with its old
        # mtime, must not be served from the cache.
        return _cached_model(self.path, file_digest(self.path), like)


PolicySpec = Scripted | Random | Saved


@functools.lru_cache(maxsize=8)
def _cached_model(path: Path, digest: str | None, like: Any) -> SB3Policy:
    return SB3Policy.load(path, like)
