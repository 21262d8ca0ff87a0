"""Disjoint seed streams, so training, demonstrations and evaluation never share a goal seed."""

from enum import IntEnum

import numpy as np

_STREAM_WIDTH = 2**27


class Stream(IntEnum):
    """Each stream owns the reset seeds [value * 2**27, (value + 1) * 2**27)."""

    EXPERT_TRAIN = 0
    EXPERT_EVAL = 1  # the expert's periodic checks while it trains
    DEMOS = 2
    APPRENTICE_TRAIN = 3
    MU_ROLLOUTS = 4
    EVALUATION = 5
    TASK_ONLY_TRAIN = 6
    TRANSFER_TRAIN = 7
    PEERS_TRAIN = 8  # the generator envs of GAIL and AIRL (experts.adversarial)


def stream_rng(stream: Stream, root_seed: int, salt: int = 0) -> np.random.Generator:
    """A generator owned by one stream, reproducible from (root_seed, salt)."""
    return np.random.default_rng([root_seed, int(stream), salt])


def draw_seeds(stream: Stream, rng: np.random.Generator, count: int) -> np.ndarray:
    """``count`` reset seeds inside ``stream``'s range, shape (count,)."""
    return int(stream) * _STREAM_WIDTH + rng.integers(0, _STREAM_WIDTH, size=count)


def episode_seeds(stream: Stream, root_seed: int, count: int, salt: int = 0) -> np.ndarray:
    """``count`` reset seeds of ``stream``, reproducible from (root_seed, salt), shape (count,)."""
    return draw_seeds(stream, stream_rng(stream, root_seed, salt), count)


def stream_of(seed: int) -> Stream:
    """The stream a reset seed was drawn from."""
    return Stream(int(seed) // _STREAM_WIDTH)


def derived_seed(root_seed: int, *key: int | str) -> int:
    """A training seed derived from the run's seed and a key (an iteration index, a name): the same key
    gives the same seed, different keys independent ones. Strings enter by their bytes."""
    entropy = [root_seed]
    for part in key:
        entropy += list(part.encode()) if isinstance(part, str) else [part]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def apprentice_seed(root_seed: int, index: int) -> int:
    """The training seed of apprentice ``index``: one per iteration, reproducible from the run's seed."""
    return derived_seed(root_seed, index)


def transfer_seed(root_seed: int, method: str, env_id: str) -> int:
    """A transferred agent's training seed: its own, distinct from every apprentice's."""
    return derived_seed(root_seed, f"transfer/{method}/{env_id}")
