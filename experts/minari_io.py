"""Demonstrations as Minari datasets, the Farama Foundation's format for offline RL and imitation data.

Export writes a run's demonstrations with the env's spec, so other tools (d3rlpy, imitation after
flattening, Minari's own utilities) read them; import reads a local dataset (``download=False``) and
checks it against the run: the env, the Dict observation with ``achieved_goal`` and ``desired_goal``, the
shapes, finite values, enough episodes, and the fixed horizon. Datasets live under Minari's root
(``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``).

Episodes shorter than the horizon (panda-gym ends an episode on success; people stop at the goal) follow
one of :data:`SHORT_RULES`: ``"refuse"`` them, or ``"hold"`` the last state to the horizon (a zero action
each added step; the arm stays where it stopped, its success and reward those of the last state).
"""

import os
import shutil
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError, first_line
from experts.demos import require_episodes
from experts.episodes import Episodes

SHORT_RULES = ("refuse", "hold")
#: The observation keys a goal-conditioned arm's demonstration must have, and each one's length
#: (the observation's is the env's).
GOAL_KEYS = ("achieved_goal", "desired_goal")
#: The seed recorded for an episode whose reset seed the dataset does not hold.
UNKNOWN_SEED = -1


def dataset_folder(dataset_id: str) -> Path:
    """Where Minari keeps the local dataset ``dataset_id``, whether it exists or not: Minari's own rule
    (``minari.storage.get_dataset_path``), here without importing Minari, so that a freshness check
    stays light."""
    root = os.environ.get("MINARI_DATASETS_PATH") or os.path.join(
        os.path.expanduser("~"), ".minari", "datasets"
    )
    return Path(root) / dataset_id


def dataset_files(dataset_id: str) -> tuple[Path, ...]:
    """The files of a local dataset, in order: what its content is (empty when it does not exist)."""
    folder = dataset_folder(dataset_id)
    return tuple(sorted(p for p in folder.rglob("*") if p.is_file())) if folder.is_dir() else ()


def export_episodes(
    episodes: Episodes, dataset_id: str, env_id: str, *, algorithm: str, description: str
) -> Path:
    """Write ``episodes`` as the new local Minari dataset ``dataset_id`` with ``env_id``'s spec; its folder.

    The episodes keep the fixed horizon: no step is terminated, the last one is truncated.
    """
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    from experts.envs import make_base_env

    folder = dataset_folder(dataset_id)
    if folder.exists():
        raise UserError(
            f"the Minari dataset {dataset_id!r} already exists ({folder}); choose another id or delete it"
        )
    env = make_base_env(env_id)
    horizon = episodes.horizon
    buffers = [
        EpisodeBuffer(
            id=e,
            seed=None if int(episodes.seeds[e]) == UNKNOWN_SEED else int(episodes.seeds[e]),
            observations={
                "observation": episodes.observation[e],
                "achieved_goal": episodes.achieved_goal[e],
                "desired_goal": episodes.desired_goal[e],
            },
            actions=episodes.action[e],
            rewards=list(episodes.true_reward[e]),
            terminations=[False] * horizon,
            truncations=[False] * (horizon - 1) + [True],
            infos={"is_success": episodes.success[e]},
        )
        for e in range(len(episodes))
    ]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            minari.create_dataset_from_buffers(
                dataset_id,
                buffers,
                env=gym.spec(env_id),
                observation_space=env.observation_space,
                action_space=env.action_space,
                algorithm_name=algorithm,
                description=description,
                requirements=["panda-gym==3.0.7"],
            )
    except (ValueError, OSError) as exc:
        shutil.rmtree(folder, ignore_errors=True)  # nothing half-written stays
        raise UserError(f"cannot write the Minari dataset {dataset_id!r}: {first_line(exc)}") from None
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    finally:
        env.close()
    return folder


def import_episodes(
    dataset_id: str, *, env_id: str, horizon: int, episodes: int, threshold: float, short: str
) -> Episodes:
    """The local Minari dataset ``dataset_id`` as episodes of exactly ``horizon`` steps, checked against
    the run (``env_id``, its spaces, at least ``episodes`` episodes); ``short`` is one of
    :data:`SHORT_RULES`. Success is recomputed from the states (distance below ``threshold``).

    Raises:
        UserError: one line naming the dataset and what is wrong.
    """
    import minari

    where = f"Minari dataset {dataset_id!r}"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            dataset = minari.load_dataset(dataset_id, download=False)
    except Exception as exc:  # noqa: BLE001  (minari raises several kinds for a missing or bad dataset)
        raise UserError(
            f"cannot load the local {where} ({first_line(exc)}); list the local ones with `minari list local`"
        ) from None
    spec = dataset.spec.env_spec
    recorded_on = spec.id if spec is not None else "no env"
    if recorded_on != env_id:
        raise UserError(
            f"{where} was recorded on {recorded_on}, this run uses {env_id}; record it on {env_id}"
        )
    _check_spaces(where, dataset.observation_space, dataset.action_space, env_id)
    require_episodes(where, dataset.total_episodes, episodes)  # before reading any episode
    indices = list(range(dataset.total_episodes))
    seeds = [meta.get("seed") for meta in dataset.storage.get_episode_metadata(indices)]
    parts = [
        _fixed_horizon(where, episode, seed, horizon, threshold, short)
        for episode, seed in zip(dataset.iterate_episodes(indices), seeds, strict=True)
    ]
    return Episodes(**{name: np.stack([p[name] for p in parts]) for name in parts[0]})


def _check_spaces(where: str, observation_space: Any, action_space: Any, env_id: str) -> None:
    import gymnasium as gym

    from experts.envs import make_base_env

    env = make_base_env(env_id)
    expected_obs, expected_action = env.observation_space, env.action_space
    env.close()
    assert isinstance(expected_obs, gym.spaces.Dict)  # make_base_env accepts goal-conditioned envs only
    if not isinstance(observation_space, gym.spaces.Dict):
        raise UserError(f"{where} has {observation_space} observations; a goal-conditioned Dict is needed")
    for key, space in expected_obs.spaces.items():
        if key not in observation_space.spaces:
            raise UserError(
                f"{where}: its observations lack the key {key!r} (they have {list(observation_space)})"
            )
        if observation_space[key].shape != space.shape:
            raise UserError(
                f"{where}: observation {key!r} has shape {observation_space[key].shape}, "
                f"{env_id} gives {space.shape}"
            )
    if action_space.shape != expected_action.shape:
        raise UserError(
            f"{where}: actions have shape {action_space.shape}, {env_id} takes {expected_action.shape}"
        )


def _fixed_horizon(  # noqa: ANN001  (episode: minari's EpisodeData)
    where: str, episode, seed: int | None, horizon: int, threshold: float, short: str
) -> dict[str, np.ndarray]:
    """One episode's arrays (:class:`Episodes` fields) cut to ``horizon`` steps, by the ``short`` rule."""
    steps = len(episode.rewards)
    observations = {
        key: np.asarray(episode.observations[key], dtype=np.float32) for key in ("observation", *GOAL_KEYS)
    }
    actions = np.asarray(episode.actions, dtype=np.float32)
    rewards = np.asarray(episode.rewards, dtype=np.float64)
    arrays: dict[str, np.ndarray] = {**observations, "actions": actions, "rewards": rewards}
    for name, array in arrays.items():
        if not np.all(np.isfinite(array)):
            raise UserError(f"{where}: episode {episode.id} has NaN or infinite {name}; clean the dataset")
    if steps > horizon:
        raise UserError(
            f"{where}: episode {episode.id} has {steps} steps, more than the run's horizon {horizon}; "
            "set [run] horizon or cut the episodes"
        )
    if steps < horizon:
        if short == "refuse":
            raise UserError(
                f"{where}: episode {episode.id} has {steps} steps, the run's horizon is {horizon}; set "
                '[demos] short_episodes = "hold" to hold its last state to the horizon, or record full '
                "episodes"
            )
        pad = horizon - steps
        observations = {
            key: np.concatenate([a, np.repeat(a[-1:], pad, axis=0)]) for key, a in observations.items()
        }
        actions = np.concatenate([actions, np.zeros((pad, actions.shape[1]), dtype=np.float32)])
    success = (
        np.linalg.norm(observations["achieved_goal"][1:] - observations["desired_goal"][1:], axis=-1)
        < threshold
    )
    if steps < horizon:  # the held steps score as the state they hold: panda-gym's sparse reward
        rewards = np.concatenate([rewards, success[steps:].astype(np.float64) - 1.0])
    return {
        **observations,
        "action": actions,
        "true_reward": rewards,
        "success": success,
        "seeds": np.int64(UNKNOWN_SEED if seed is None else seed),
    }
