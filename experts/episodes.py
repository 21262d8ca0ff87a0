"""Fixed-horizon episodes as arrays, and their files: numpy only, so reading them loads no simulator."""

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.errors import UserError
from common.files import write_npz


@dataclass(frozen=True)
class Episodes:
    """Fixed-horizon episodes; E episodes of T steps.

    Attributes:
        observation: (E, T + 1, obs_dim), states s_0 .. s_T.
        achieved_goal: (E, T + 1, 3), end-effector positions.
        desired_goal: (E, T + 1, 3), the goal (constant within an episode).
        action: (E, T, 3).
        true_reward: (E, T), the task's sparse reward after each action.
        success: (E, T), whether the state after action t is within the threshold.
        seeds: (E,), the reset seed of each episode.
    """

    observation: np.ndarray
    achieved_goal: np.ndarray
    desired_goal: np.ndarray
    action: np.ndarray
    true_reward: np.ndarray
    success: np.ndarray
    seeds: np.ndarray

    def __post_init__(self) -> None:
        e, t1 = self.achieved_goal.shape[:2]
        expected = {
            "observation": (e, t1),
            "desired_goal": (e, t1),
            "action": (e, t1 - 1),
            "true_reward": (e, t1 - 1),
            "success": (e, t1 - 1),
            "seeds": (e,),
        }
        for name, lead in expected.items():
            if getattr(self, name).shape[: len(lead)] != lead:
                raise ValueError(f"episodes field {name} has shape {getattr(self, name).shape}, needs {lead}")

    @property
    def horizon(self) -> int:
        return self.action.shape[1]

    def __len__(self) -> int:
        return self.action.shape[0]

    @property
    def final_success(self) -> np.ndarray:
        """(E,) success at the last step: the arm is at the goal when the episode ends."""
        return self.success[:, -1]

    @property
    def returns(self) -> np.ndarray:
        """(E,) undiscounted true return."""
        return self.true_reward.sum(axis=1)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every field by name, the arrays themselves (no copies)."""
        return {name: getattr(self, name) for name in Episodes.__dataclass_fields__}

    def take(self, index: slice | np.ndarray) -> "Episodes":
        """The episodes ``index`` selects, in that order."""
        return Episodes(**{name: array[index] for name, array in self.arrays().items()})

    @staticmethod
    def concatenate(parts: "list[Episodes]") -> "Episodes":
        fields = Episodes.__dataclass_fields__
        return Episodes(**{name: np.concatenate([getattr(p, name) for p in parts]) for name in fields})


def save_episodes(path: Path, episodes: Episodes) -> None:
    """Write ``episodes`` as an .npz file, atomically."""
    write_npz(path, episodes.arrays())


def load_episodes(path: Path, fix: str) -> Episodes:
    """Read a file of :func:`save_episodes`; a missing or damaged one is a UserError ending in ``fix``."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return Episodes(**{name: data[name] for name in Episodes.__dataclass_fields__})
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise UserError(f"rollout episodes {path} cannot be read ({exc}); {fix}") from None
