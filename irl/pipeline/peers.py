"""The peers stage: GAIL and AIRL from imitation on the run's demonstrations, scored like every policy.

Outside the pipeline (minutes of training, and an optional extra: ``make install-peers``). Each method of
``[peers] methods`` trains once, up to the last of ``[peers] budgets``; its generator (``[peers]
generator``, PPO by default) is kept at every budget and scored on the evaluation seeds, as every policy
is in ``evaluate``: success, return, style violation, ||mu - mu_E||, with the env steps and seconds it
had taken. The generators train on the demonstrations' goals, as the apprentices do. With ``[peers]
yardstick`` the same generator learner is trained once more, on the true reward (``true-reward``, as
``irl transfer``'s yardstick): what an adversarial reward is worth is read against it.

AIRL's reward network is kept beside each of its generators (``airl_reward.pt``, imitation's
``BasicShapedRewardNet``, whose ``base`` is the reward AIRL recovers). It reads the flattened observation
and the action of this env: it can score or train agents wherever those are the same (other goals,
other starts of ``PandaReach-v3``), not in joint control, whose actions are 7 joint steps. It is not
transferred here.

``gail-her`` and ``airl-her`` are the same adversarial rewards on the apprentices' learner
(:mod:`experts.adversarial_her`: over phi, relabelled by HER), trained for ``[peers] her_timesteps`` env
steps; their yardstick (``true-reward-her``) is that learner on the true reward for as many. Each keeps
its model (``model.zip``) and, but for the yardstick, its discriminator (``discriminator.pt``).
"""

import dataclasses
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from common.files import content_key, file_digest, finished_with_key, staged_folder, write_json
from common.records import to_json_data, write_record
from experts.adversarial import PeerSettings, require_imitation, train_peer, train_yardstick
from experts.adversarial_her import SameLearnerSettings, train_same_learner
from experts.demos import load_demos
from experts.episodes import Episodes
from experts.policies import Generator, Saved
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, derived_seed, episode_seeds
from experts.training import save_model, train
from features import LinearReward
from irl.config import IMITATION_METHODS, SAME_LEARNER_METHODS, Config
from irl.pipeline.evaluate import policy_scores
from irl.pipeline.freshness import Log
from irl.pipeline.job import StageJob
from irl.pipeline.records import load_expert_features
from irl.pipeline.rundir import (
    DISCRIMINATOR,
    SAME_LEARNER_YARDSTICK,
    TRUE_REWARD_AGENT,
    RunPaths,
    budget_folder,
)
from irl.pipeline.schemas import PeerResults, Scores, scores_from
from irl.pipeline.wiring import agent_settings, env_settings, feature_map_of, rollout_runner, true_weights

GENERATOR = "generator.zip"
AIRL_REWARD = "airl_reward.pt"
MODEL = "model.zip"  # a same-learner agent
#: The agents that train on [apprentice]'s learner, not on imitation's generator.
ON_THE_APPRENTICES_LEARNER = (*SAME_LEARNER_METHODS, SAME_LEARNER_YARDSTICK)
YARDSTICKS = (TRUE_REWARD_AGENT, SAME_LEARNER_YARDSTICK)


def _key(config: Config, paths: RunPaths, method: str) -> str:
    """Everything a method's training depends on: finished work is reused only when it is equal."""
    sections = config.to_dict()
    own = (
        ("her_timesteps", "her_round", "her_disc_updates", "seed")
        if method in ON_THE_APPRENTICES_LEARNER
        else ("budgets", "generator", "seed")
    )
    record = {
        "method": method,
        "demos": None if method in YARDSTICKS else file_digest(paths.demos),
        "config": {k: sections[k] for k in ("run", "style", "features", "evaluate")},
        "peers": {k: sections["peers"][k] for k in own},
        "apprentice": sections["apprentice"] if method in ON_THE_APPRENTICES_LEARNER else None,
        "style": config.expert.style,
        "region": config.demos.goal_region,
    }
    return content_key(record)


def _score_kept(
    config: Config,
    staging: Path,
    method: str,
    record: dict[str, Any],
    mu_expert: np.ndarray,
    runner: RolloutRunner,
    log: Log,
) -> Scores:
    """The generator ``method`` kept at one budget (``record``), scored on the evaluation seeds."""
    seeds = episode_seeds(Stream.EVALUATION, config.run.seed, config.evaluate.episodes)
    kept = staging / budget_folder(record["budget"])
    policy = Saved(kept / MODEL) if method in ON_THE_APPRENTICES_LEARNER else Generator(kept / GENERATOR)
    entry = policy_scores(
        config,
        runner.run(policy, seeds),
        mu_expert,
        kind="peer",
        method=method,
        budget=record["budget"],
        train_env_steps=record["env_steps"],
        train_wall_s=record["wall_s"],
        learner=record.get("learner", ""),
    )
    violation = "" if entry.style is None else f", violation {entry.style.violation_rate:.3f}"
    log(
        f"peers: {method} at {record['env_steps']} env steps ({record['wall_s']:.0f} s): "
        f"success {entry.success_rate:.3f}{violation}, ||mu - mu_E|| {entry.mu_distance:.3f}"
    )
    return entry


def _train_imitation(config: Config, method: str, demos: Episodes, staging: Path) -> list[dict[str, Any]]:
    """imitation's GAIL or AIRL (or their generator on the true reward, :data:`TRUE_REWARD_AGENT`) to
    every budget, each generator kept in ``staging``; the records of what was kept."""
    import torch

    budgets = tuple(config.peers.budgets)
    seed = derived_seed(config.peers.seed, f"peers/{method}")
    settings = PeerSettings(method, budgets, config.features.gamma, seed, config.peers.generator)

    def keep(budget: int, generator: Any, reward_net: Any) -> None:
        kept = staging / budget_folder(budget)
        kept.mkdir()
        generator.save(kept / GENERATOR)
        if method == "airl":
            torch.save(reward_net.state_dict(), kept / AIRL_REWARD)

    run, goals = config.run, config.demo_goal_filter()
    if method == TRUE_REWARD_AGENT:  # r* = w* . phi - c, unit-normalised as transfer's yardstick
        reward = LinearReward.for_apprentice(feature_map_of(config), true_weights(config)[0])
        return train_yardstick(settings, reward, run.env_id, run.horizon, keep, goals)
    return train_peer(settings, demos, run.env_id, run.horizon, keep, goals)


def _train_on_the_apprentices_learner(
    config: Config, method: str, demos: Episodes, staging: Path
) -> list[dict[str, Any]]:
    """gail-her or airl-her (or the learner on the true reward, :data:`SAME_LEARNER_YARDSTICK`) for
    ``[peers] her_timesteps``, kept in ``staging``; the record of what was kept."""
    import torch

    cfg = config.peers
    agent = dataclasses.replace(
        agent_settings(config.apprentice, config.features.gamma), timesteps=cfg.her_timesteps
    )
    seed = derived_seed(cfg.seed, f"peers/{method}")
    # On the demonstrations' goals, as the apprentices and imitation's generators.
    env = dataclasses.replace(
        env_settings(config, Stream.PEERS_TRAIN, seed), goal_ok=config.demo_goal_filter()
    )
    kept = staging / budget_folder(cfg.her_timesteps)
    kept.mkdir()
    if method == SAME_LEARNER_YARDSTICK:
        reward = LinearReward.for_apprentice(feature_map_of(config), true_weights(config)[0])
        model, metrics = train(agent, dataclasses.replace(env, reward_fn=reward), progress_bar=False)
    else:
        settings = SameLearnerSettings(method, cfg.her_round, cfg.her_disc_updates, seed)
        model, disc, metrics = train_same_learner(settings, agent, env, demos, feature_map_of(config))
        torch.save(disc.state_dict(), kept / DISCRIMINATOR)
    save_model(model, kept / MODEL)
    return [
        {
            "budget": cfg.her_timesteps,
            "env_steps": metrics["timesteps"],
            "wall_s": metrics["train_wall_s"],
            "learner": metrics["learner"],
        }
    ]


def _train_and_score(
    config: Config,
    paths: RunPaths,
    method: str,
    demos: Episodes,
    mu_expert: np.ndarray,
    runner: RolloutRunner,
    log: Log,
) -> list[Scores]:
    """Train ``method`` (or a yardstick of :data:`YARDSTICKS`) and score what it kept; its folder
    appears whole."""
    folder, key = paths.peer(method), _key(config, paths, method)
    if (done := finished_with_key(folder, key, "peer metrics", "peers --force")) is not None:
        log(f"peers: {method}: finished earlier; reused")
        return [scores_from(agent, str(folder / "metrics.json")) for agent in done["agents"]]
    on_apprentices = method in ON_THE_APPRENTICES_LEARNER
    steps = config.peers.her_timesteps if on_apprentices else config.peers.budgets[-1]
    source = "the true reward" if method in YARDSTICKS else f"{len(demos)} demonstrations"
    log(f"peers: {method}: training on {source} to {steps} env steps")
    with staged_folder(folder) as staging:
        start = time.perf_counter()
        trainer = _train_on_the_apprentices_learner if on_apprentices else _train_imitation
        trained = trainer(config, method, demos, staging)
        agents = [_score_kept(config, staging, method, record, mu_expert, runner, log) for record in trained]
        write_json(
            staging / "metrics.json",
            {"key": key, "agents": to_json_data(agents), "wall_s": round(time.perf_counter() - start, 3)},
        )
    return agents


def _learners(config: Config) -> list[str]:
    """The methods, then the yardstick of each learner among them (imitation's alone when none)."""
    methods, yardsticks = config.peers.methods, []
    if config.peers.yardstick:
        if not methods or set(methods) & set(IMITATION_METHODS):
            yardsticks.append(TRUE_REWARD_AGENT)
        if set(methods) & set(SAME_LEARNER_METHODS):
            yardsticks.append(SAME_LEARNER_YARDSTICK)
    return [*methods, *yardsticks]


def run_peers(job: StageJob) -> None:
    """GAIL, AIRL (imitation's and the same-learner ones) and their yardsticks, scored on the evaluation
    seeds -> ``peers/results.json``."""
    config, paths, log = job.config, job.paths, job.log
    if config.peers.methods:
        require_imitation()  # before anything is read or written: the extra is missing
    demos = load_demos(paths.demos, env_id=config.run.env_id, horizon=config.run.horizon)
    mu_expert = np.asarray(load_expert_features(config, paths)["mu"])
    if job.force and paths.peers_dir.exists():
        shutil.rmtree(paths.peers_dir)
    agents: list[Scores] = []
    with rollout_runner(config) as runner:
        for method in _learners(config):
            agents += _train_and_score(config, paths, method, demos, mu_expert, runner, log)
    results = PeerResults(
        budgets=list(config.peers.budgets),
        demo_episodes=len(demos),
        generator=config.peers.generator,
        agents=tuple(agents),
    )
    write_record(paths.peers_results, results)
    log(f"peers: {len(agents)} generators scored -> {paths.peers_results}")
