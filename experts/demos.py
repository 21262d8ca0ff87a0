"""The demonstrations file ``demos.npz``: writing it and validating everything on the way back in."""

import zipfile
from pathlib import Path

import numpy as np

from common.errors import UserError
from common.files import write_npz
from experts.episodes import Episodes

SCHEMA_VERSION = 1
ARRAY_FIELDS = ("observation", "achieved_goal", "desired_goal", "action", "true_reward", "success", "seeds")
META_FIELDS = ("schema_version", "env_id", "horizon", "seed")


def save_demos(path: Path, episodes: Episodes, *, env_id: str, seed: int) -> None:
    """Write ``episodes`` with the schema version, env id, horizon and seed, atomically."""
    arrays = episodes.arrays()
    meta = {"schema_version": SCHEMA_VERSION, "env_id": env_id, "horizon": episodes.horizon, "seed": seed}
    write_npz(path, {**arrays, **{k: np.asarray(v) for k, v in meta.items()}})


def require_episodes(source: str, have: int, need: int) -> None:
    """Refuse demonstrations ``source`` holding fewer than the run's ``[demos] episodes``."""
    if have < need:
        raise UserError(
            f"{source} holds {have} episodes, fewer than [demos] episodes = {need}; lower it or record more"
        )


def load_demos(
    path: Path, *, env_id: str, horizon: int, fix: str = "regenerate it with `irl demos --force`"
) -> Episodes:
    """Load and validate ``demos.npz`` (or a file of its schema) against the run's env id and horizon.

    Raises:
        UserError: one line naming the file, the problem and ``fix``, for anything not a valid file.
    """
    if not path.is_file():
        raise UserError(f"demonstrations {path} do not exist; run `irl demos` first")
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {name: data[name] for name in data.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise UserError(f"demonstrations {path} are not a readable .npz file ({exc}); {fix}") from None
    missing = [k for k in (*META_FIELDS, *ARRAY_FIELDS) if k not in contents]
    if missing:
        raise UserError(f"demonstrations {path} lack the key(s) {', '.join(missing)}; {fix}")
    version = int(contents["schema_version"])
    if version != SCHEMA_VERSION:
        raise UserError(
            f"demonstrations {path} have schema version {version}, expected {SCHEMA_VERSION}; {fix}"
        )
    if str(contents["env_id"]) != env_id:
        raise UserError(
            f"demonstrations {path} were recorded on {contents['env_id']}, this run uses {env_id}; {fix}"
        )
    if int(contents["horizon"]) != horizon:
        raise UserError(
            f"demonstrations {path} have horizon {int(contents['horizon'])}, this run uses {horizon}; {fix}"
        )
    arrays = {k: contents[k] for k in ARRAY_FIELDS}
    _check_arrays(path, arrays, horizon, fix)
    return Episodes(**arrays)


def _check_arrays(path: Path, arrays: dict[str, np.ndarray], horizon: int, fix: str) -> None:
    episodes = arrays["achieved_goal"].shape[0] if arrays["achieved_goal"].ndim else 0
    if episodes == 0:
        raise UserError(f"demonstrations {path} hold no episodes; {fix}")
    obs_dim = arrays["observation"].shape[-1] if arrays["observation"].ndim == 3 else -1
    expected = {
        "observation": (episodes, horizon + 1, obs_dim),
        "achieved_goal": (episodes, horizon + 1, 3),
        "desired_goal": (episodes, horizon + 1, 3),
        "action": (episodes, horizon, 3),
        "true_reward": (episodes, horizon),
        "success": (episodes, horizon),
        "seeds": (episodes,),
    }
    for name, shape in expected.items():
        array = arrays[name]
        if array.shape != shape:
            raise UserError(f"demonstrations {path}: {name} has shape {array.shape}, expected {shape}; {fix}")
        if name == "success":
            if array.dtype != np.bool_:
                raise UserError(
                    f"demonstrations {path}: success has dtype {array.dtype}, expected bool; {fix}"
                )
            continue
        if not np.issubdtype(array.dtype, np.number):
            raise UserError(f"demonstrations {path}: {name} has dtype {array.dtype}, expected numbers; {fix}")
        if not np.all(np.isfinite(array)):
            raise UserError(f"demonstrations {path}: {name} contains NaN or infinite values; {fix}")
