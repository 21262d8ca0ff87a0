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
"""

import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from common.files import content_key, file_digest, finished_with_key, staged_folder, write_json
from common.records import to_json_data, write_record
from experts.adversarial import PeerSettings, require_imitation, train_peer, train_yardstick
from experts.demos import load_demos
from experts.episodes import Episodes
from experts.policies import Generator
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, derived_seed, episode_seeds
from features import LinearReward
from irl.config import Config
from irl.pipeline.evaluate import policy_scores
from irl.pipeline.freshness import Log
from irl.pipeline.job import StageJob
from irl.pipeline.records import load_expert_features
from irl.pipeline.rundir import TRUE_REWARD_AGENT, RunPaths
from irl.pipeline.schemas import PeerResults, Scores, scores_from
from irl.pipeline.wiring import feature_map_of, rollout_runner, true_weights

GENERATOR = "generator.zip"
AIRL_REWARD = "airl_reward.pt"


def _key(config: Config, paths: RunPaths, method: str) -> str:
    """Everything a method's training depends on: finished work is reused only when it is equal."""
    sections = config.to_dict()
    record = {
        "method": method,
        "demos": None if method == TRUE_REWARD_AGENT else file_digest(paths.demos),
        "config": {k: sections[k] for k in ("run", "style", "features", "evaluate")},
        "peers": {k: sections["peers"][k] for k in ("budgets", "generator", "seed")},
        "style": config.expert.style,
        "region": config.demos.goal_region,
    }
    return content_key(record)


def _budget_folder(budget: int) -> str:
    return f"budget_{budget}"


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
    episodes = runner.run(Generator(staging / _budget_folder(record["budget"]) / GENERATOR), seeds)
    entry = policy_scores(
        config,
        episodes,
        mu_expert,
        kind="peer",
        method=method,
        budget=record["budget"],
        train_env_steps=record["env_steps"],
        train_wall_s=record["wall_s"],
    )
    violation = "" if entry.style is None else f", violation {entry.style.violation_rate:.3f}"
    log(
        f"peers: {method} at {record['env_steps']} env steps ({record['wall_s']:.0f} s): "
        f"success {entry.success_rate:.3f}{violation}, ||mu - mu_E|| {entry.mu_distance:.3f}"
    )
    return entry


def _train_and_score(
    config: Config,
    paths: RunPaths,
    method: str,
    demos: Episodes,
    mu_expert: np.ndarray,
    runner: RolloutRunner,
    log: Log,
) -> list[Scores]:
    """Train ``method`` (or the yardstick, :data:`TRUE_REWARD_AGENT`) to every budget and score each
    kept generator; its folder appears whole."""
    import torch

    folder, key = paths.peer(method), _key(config, paths, method)
    if (done := finished_with_key(folder, key, "peer metrics", "peers --force")) is not None:
        log(f"peers: {method}: finished earlier; reused")
        return [scores_from(agent, str(folder / "metrics.json")) for agent in done["agents"]]
    budgets = tuple(config.peers.budgets)
    seed = derived_seed(config.peers.seed, f"peers/{method}")
    settings = PeerSettings(method, budgets, config.features.gamma, seed, config.peers.generator)
    source = "the true reward" if method == TRUE_REWARD_AGENT else f"{len(demos)} demonstrations"
    log(f"peers: {method}: training on {source} to {budgets[-1]} env steps")
    with staged_folder(folder) as staging:

        def keep(budget: int, generator: Any, reward_net: Any) -> None:
            kept = staging / _budget_folder(budget)
            kept.mkdir()
            generator.save(kept / GENERATOR)
            if method == "airl":
                torch.save(reward_net.state_dict(), kept / AIRL_REWARD)

        start = time.perf_counter()
        run, goals = config.run, config.demo_goal_filter()
        if method == TRUE_REWARD_AGENT:  # r* = w* . phi - c, unit-normalised as transfer's yardstick
            reward = LinearReward.for_apprentice(feature_map_of(config), true_weights(config)[0])
            trained = train_yardstick(settings, reward, run.env_id, run.horizon, keep, goals)
        else:
            trained = train_peer(settings, demos, run.env_id, run.horizon, keep, goals)
        agents = [_score_kept(config, staging, method, record, mu_expert, runner, log) for record in trained]
        write_json(
            staging / "metrics.json",
            {"key": key, "agents": to_json_data(agents), "wall_s": round(time.perf_counter() - start, 3)},
        )
    return agents


def run_peers(job: StageJob) -> None:
    """GAIL, AIRL and their yardstick at every budget, scored on the evaluation seeds ->
    ``peers/results.json``."""
    config, paths, log = job.config, job.paths, job.log
    if config.peers.methods:
        require_imitation()  # before anything is read or written: the extra is missing
    demos = load_demos(paths.demos, env_id=config.run.env_id, horizon=config.run.horizon)
    mu_expert = np.asarray(load_expert_features(config, paths)["mu"])
    if job.force and paths.peers_dir.exists():
        shutil.rmtree(paths.peers_dir)
    agents: list[Scores] = []
    learners = [*config.peers.methods, *([TRUE_REWARD_AGENT] if config.peers.yardstick else [])]
    with rollout_runner(config) as runner:
        for method in learners:
            agents += _train_and_score(config, paths, method, demos, mu_expert, runner, log)
    results = PeerResults(
        budgets=list(config.peers.budgets),
        demo_episodes=len(demos),
        generator=config.peers.generator,
        agents=tuple(agents),
    )
    write_record(paths.peers_results, results)
    log(f"peers: {len(agents)} generators scored -> {paths.peers_results}")
