"""The simulator layer built from the config: learner settings, rollout runners, the expert policy.

The simulator's modules (torch, SB3, panda-gym: about a second to import) are imported by the functions
that need them, so a stage that only reads files (features, report) starts without them.
"""

import contextlib
import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from experts.episodes import Episodes
from features import FeatureMap, LinearReward, get_feature_map
from irl.config import JOINT_CONTROL_ENVS, AgentConfig, Config

if TYPE_CHECKING:
    from experts.envs import EnvSettings, EnvVariant, RewardFn
    from experts.rollouts import RolloutRunner
    from experts.seeding import Stream
    from experts.training import AgentSettings


def agent_settings(section: AgentConfig, gamma: float) -> "AgentSettings":
    """The learner settings of an [expert] or [apprentice] section, with the run's one gamma."""
    from experts.training import AgentSettings

    keys = {f.name for f in dataclasses.fields(AgentSettings)} - {"gamma", "net_arch", *TRANSFER_ONLY}
    values = {key: getattr(section, key) for key in keys}
    return AgentSettings(**values, gamma=gamma, net_arch=tuple(section.net_arch))


#: AgentSettings fields that only [transfer] sets (no [expert] or [apprentice] key holds them).
TRANSFER_ONLY = ("target_entropy_per_dim", "initial_entropy_coef")

#: The stages that train RL agents, and which section's learner trains them.
LEARNER_SECTIONS = {
    "expert": "expert",
    "task-only": "apprentice",
    "learn": "apprentice",
    "transfer": "apprentice",
}


def transfer_settings(config: Config, env_id: str) -> "AgentSettings":
    """The learner of the transfer agents in ``env_id``: [apprentice]'s, with what [transfer] sets of its
    own for that env (``net_arch`` [] and ``gradient_steps`` -1 keep [apprentice]'s)."""
    cfg, apprentice = config.transfer, config.apprentice
    own = cfg.learner_in(env_id)
    return dataclasses.replace(
        agent_settings(apprentice, config.features.gamma),
        algo=own["algo"],
        timesteps=cfg.timesteps,
        learning_rate=cfg.learning_rate,
        net_arch=tuple(own["net_arch"] or apprentice.net_arch),
        gradient_steps=apprentice.gradient_steps if own["gradient_steps"] == -1 else own["gradient_steps"],
        target_entropy_per_dim=own["target_entropy_per_dim"],
        initial_entropy_coef=own["initial_entropy_coef"],
    )


def transfer_learner(config: Config) -> str:
    """The learner of the transfer agents (e.g. ``sbx tqc + HER, 16 gradient steps every 8 env steps``),
    or, where [transfer] gives joint control another one, each env's after its id."""
    names = {env_id: _transfer_learner_in(config, env_id) for env_id in config.transfer.envs}
    if len(set(names.values())) == 1:
        return next(iter(names.values()))
    return "; ".join(f"{env_id}: {name}" for env_id, name in names.items())


def _transfer_learner_in(config: Config, env_id: str) -> str:
    own = config.transfer.learner_in(env_id)
    name = transfer_settings(config, env_id).learner
    name = name if own["reward_scale"] == 1.0 else f"{name}, rewards x {own['reward_scale']:g}"
    if not own["hold"]:
        return name
    margin = f", less {own['hold_margin']:g} of its action's value" if own["hold_margin"] else ""
    return f"{name}, stays where its critic rates staying as high{margin}"


def stage_learner(stage: str, config: Config) -> str | None:
    """The learner that trains the agents of ``stage`` (e.g. ``sbx td3 + HER, every step``), None for a
    stage that trains no RL agent or a scripted expert."""
    section_name = LEARNER_SECTIONS.get(stage)
    if section_name is None or (stage == "expert" and config.expert.algo == "scripted"):
        return None
    if stage == "transfer":
        name = transfer_learner(config)
    else:  # the name reads no gamma
        name = agent_settings(getattr(config, section_name), config.features.gamma).learner
    demos = min(config.apprentice.demo_episodes, config.demos.episodes) if stage == "learn" else 0
    return f"{name}, {demos} demonstrations in each buffer" if demos else name


def expert_code_version(config: Config) -> str | None:
    """What the expert stage computes with besides its config (a line of its parameter file): the
    scripted controller's version, where above 1; for a trained expert with periodic checks, that a
    check no longer reseeds its learner (2026-12-22: with one rollout worker it did), so older run
    folders retrain it. On every worker count alike, so that ``[compute]`` still never reruns a stage.
    Elsewhere nothing: those folders stay up to date."""
    from experts.scripted_versions import SCRIPTED_VERSIONS

    cfg = config.expert
    if config.demos.imported:
        return None
    if cfg.algo != "scripted":
        return "checks leave the learner's random state alone" if cfg.check_every > 0 else None
    version = SCRIPTED_VERSIONS[cfg.style]
    return None if version == 1 else f"scripted {cfg.style} controller, version {version}"


def feature_map_of(config: Config) -> FeatureMap:
    """phi of the run: [features] map with the [style] geometry."""
    return get_feature_map(config.features.map, config.style.geometry())


def env_settings(
    config: Config,
    stream: "Stream",
    seed: int,
    *,
    reward_fn: "RewardFn | None" = None,
    env_id: str | None = None,
    variant: "EnvVariant | None" = None,
) -> "EnvSettings":
    """An env of the run (or of ``env_id``, as ``variant`` changes it): its horizon and the goals its
    style can be kept for, reset from ``stream`` and ``seed``; with ``reward_fn`` in place of the task's."""
    from experts.envs import PLAIN, EnvSettings

    return EnvSettings(
        env_id or config.run.env_id,
        config.run.horizon,
        stream,
        seed,
        reward_fn=reward_fn,
        goal_ok=config.goal_filter(),
        variant=variant or PLAIN,
    )


def env_variant(config: Config, env_id: str) -> "EnvVariant":
    """How ``[transfer]`` departs from panda-gym in ``env_id``: the joint angles in joint control's
    observation, and starts drawn in the start box where the run's style can be kept from them."""
    from experts.envs import EnvVariant, StartBox

    cfg, style = config.transfer, config.run_style
    starts = None
    if cfg.start_box:
        low, high = (tuple(corner) for corner in cfg.start_box)
        starts = StartBox(low, high, style.start_ok if style.active else None)  # type: ignore[arg-type]
    return EnvVariant(joint_angles=cfg.joint_angles and env_id in JOINT_CONTROL_ENVS, starts=starts)


def rollout_runner(
    config: Config,
    env_id: str | None = None,
    demo_goals: bool = False,
    variant: "EnvVariant | None" = None,
) -> "RolloutRunner":
    """A runner on the run's env (or ``env_id``, as ``variant`` changes it) and goals (or, with
    ``demo_goals``, the demonstrations' goals: those of [demos] goal_region too); inside
    :func:`one_rollout_pool`, the run's own runner is the one that block keeps open."""
    from experts.envs import PLAIN
    from experts.rollouts import RolloutRunner

    variant = variant or PLAIN
    goal_ok = config.demo_goal_filter() if demo_goals else config.goal_filter()
    own = env_id in (None, config.run.env_id) and not (demo_goals and config.demo_region is not None)
    own = own and variant == PLAIN
    if own and _shared.active and _shared.runner is not None:
        return _shared.runner
    runner = RolloutRunner(
        env_id or config.run.env_id,
        config.run.horizon,
        workers=config.compute.workers,
        goal_ok=goal_ok,
        shared=own and _shared.active,
        variant=variant,
    )
    if own and _shared.active:
        _shared.runner = runner
    return runner


class _SharedRunner:
    active = False
    runner: "RolloutRunner | None" = None


_shared = _SharedRunner()


@contextlib.contextmanager
def one_rollout_pool() -> Iterator[None]:
    """Every stage run inside this block rolls out on one runner (made by the first that needs one):
    its worker processes start once (importing the simulator, building envs: seconds) instead of once
    per stage. All those stages must be of one run's config."""
    _shared.active = True
    try:
        yield
    finally:
        if _shared.runner is not None:
            _shared.runner.close()
        _shared.active, _shared.runner = False, None


def features_of(episodes: Episodes, feature_map: FeatureMap) -> np.ndarray:
    """phi of the states reached after each action, shape (E, T, k)."""
    return feature_map(episodes.achieved_goal[:, 1:], episodes.desired_goal[:, 1:])


def true_weights(config: Config) -> tuple[np.ndarray, float]:
    """(w*, c) of the run's true reward r* = w* . phi - c over its feature map: success - 1 is the task's
    sparse reward (``phi[0]`` is the success indicator, so w* = e_0, c = 1); a style adds its cost on
    its feature."""
    dim = feature_map_of(config).dim
    if config.run_style.active:
        return config.run_style.true_weights(dim - 1)
    return np.eye(dim)[0], 1.0


def true_reward(config: Config) -> LinearReward | None:
    """The style expert's reward r* = w* . phi - c (None without a style: the env's own reward)."""
    if not config.run_style.active:
        return None
    w_star, c = true_weights(config)
    return LinearReward(feature_map_of(config), w_star, -c)


def demo_source_files(config: Config) -> tuple[Path, ...]:
    """The files an imported ``[demos] source`` is made of (none for the expert's own demonstrations):
    inputs of the expert stage, so that a changed dataset is imported again."""
    demos = config.demos
    if not demos.imported:
        return ()
    if demos.source_is_file:
        return (Path(demos.source),)
    from experts.minari_io import dataset_files

    return dataset_files(demos.source)
