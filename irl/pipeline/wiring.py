"""The simulator layer built from the config: learner settings, rollout runners, the expert policy."""

import numpy as np

from common.files import read_json
from experts.policies import PolicySpec, Saved, Scripted
from experts.rollouts import Episodes, RolloutRunner
from experts.training import AgentSettings
from features import FeatureMap
from irl.config import AgentConfig, Config
from irl.pipeline.rundir import RunPaths


def agent_settings(section: AgentConfig, gamma: float) -> AgentSettings:
    return AgentSettings(
        algo=section.algo,
        timesteps=section.timesteps,
        learning_rate=section.learning_rate,
        batch_size=section.batch_size,
        tau=section.tau,
        gamma=gamma,
        net_arch=tuple(section.net_arch),
        buffer_size=section.buffer_size,
        learning_starts=section.learning_starts,
        her_strategy=section.her_strategy,
        her_k=section.her_k,
        noise=section.noise,
        noise_sigma=section.noise_sigma,
    )


def rollout_runner(config: Config) -> RolloutRunner:
    return RolloutRunner(config.run.env_id, config.run.horizon, workers=config.compute.workers)


def expert_policy(config: Config, paths: RunPaths) -> PolicySpec:
    """The expert as a policy spec: the scripted controller or the trained SB3 model."""
    metrics = read_json(paths.expert_metrics, "expert metrics", "expert")
    if metrics.get("algo") == "scripted":
        return Scripted(config.expert.scripted_gain)
    return Saved(paths.expert_model)


def features_of(episodes: Episodes, feature_map: FeatureMap) -> np.ndarray:
    """phi of the states reached after each action, shape (E, T, k)."""
    return feature_map(episodes.achieved_goal[:, 1:], episodes.desired_goal[:, 1:])


def apprentice_seed(root_seed: int, index: int) -> int:
    """The training seed of apprentice ``index``: one per iteration, reproducible from the run's seed."""
    return int(np.random.SeedSequence([root_seed, index]).generate_state(1)[0])
