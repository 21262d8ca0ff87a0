"""The transfer stage: each method's recovered reward trains a fresh agent somewhere else.

For every method and every env of ``[transfer] envs``, a TD3/DDPG + HER agent learns from scratch (no
warm start, no reused buffer, a seed of its own) on r = w . phi, where w is the reward of the method's
apprentice with the largest mixture weight (ties: the later one; for MWAL's uniform mixture, the last):
that apprentice's behaviour is the one the method found closest to the expert, so its w is the reward
the method vouches for. (The final w of a converged loop only separates mu_E from a hull it already
nearly contains, and is mostly noise.) Each agent is scored like every policy in ``evaluate``: true
success, return, style metrics, and seen against unseen goals under a ``[demos] goal_region``.
"""

import dataclasses
import hashlib
import json
import os
import shutil
import time
from typing import Any

import numpy as np

from common.files import make_staging_dir, read_json, to_json, write_json
from experts.episodes import Episodes
from experts.seeding import Stream, episode_seeds
from features import LinearReward
from irl.config import Config
from irl.maths.stats import summarise_true_task
from irl.maths.style import summarise_style
from irl.pipeline.freshness import Log, StageStamp
from irl.pipeline.history import load_history
from irl.pipeline.records import require
from irl.pipeline.rundir import RunPaths
from irl.pipeline.wiring import agent_settings, feature_map_of, goal_filter, goal_split, rollout_runner


def transfer_weights(history: dict[str, Any]) -> tuple[int, np.ndarray]:
    """(index, w) of the apprentice with the largest mixture weight; ties go to the later apprentice."""
    mixture = history["mixture"]
    lam, indices = np.asarray(mixture["lambda"]), mixture["indices"]
    best = max(range(len(indices)), key=lambda j: (round(float(lam[j]), 9), indices[j]))
    iteration = next(it for it in history["iterations"] if it["index"] == indices[best])
    return int(iteration["index"]), np.asarray(iteration["w"], dtype=np.float64)


def agent_seed(root_seed: int, method: str, env_id: str) -> int:
    """A transferred agent's training seed: its own, distinct from every apprentice's."""
    text = f"transfer/{method}/{env_id}".encode()
    return int(np.random.SeedSequence([root_seed, *text]).generate_state(1)[0])


def score(config: Config, episodes: Episodes) -> dict[str, Any]:
    """True-task summary, style metrics and the seen / unseen split of one policy's episodes."""
    entry: dict[str, Any] = summarise_true_task(episodes.final_success, episodes.returns)
    style = config.run_style
    if style.active:
        entry["style"] = summarise_style(style, episodes.achieved_goal, episodes.desired_goal)
    split = goal_split(config, episodes)
    if split is not None:
        entry["goals"] = split
    return entry


def _agent_key(config: Config, method: str, env_id: str, w: np.ndarray) -> str:
    """Everything a transferred agent depends on, as a digest: a finished agent is reused only if equal."""
    record = {
        "method": method,
        "env_id": env_id,
        "w": np.round(w, 9).tolist(),
        "config": {k: config.to_dict()[k] for k in ("run", "style", "features", "apprentice", "transfer")},
        "style": config.expert.style,
        "episodes": config.evaluate.episodes,
        "region": config.demos.goal_region,
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def _train_and_score(
    config: Config, paths: RunPaths, method: str, env_id: str, w: np.ndarray, log: Log
) -> dict[str, Any]:
    """Train one agent from scratch on w . phi in ``env_id`` and score it; its folder appears whole."""
    from experts.policies import Saved
    from experts.training import save_model, train

    cfg, run = config.transfer, config.run
    folder = paths.transfer_agent(method, env_id)
    key = _agent_key(config, method, env_id, w)
    if (folder / "metrics.json").is_file():
        done = read_json(folder / "metrics.json", "transfer metrics", "transfer --force")
        if done.get("key") == key:
            log(f"transfer: {method} in {env_id}: finished earlier; reused")
            return done
    reward = LinearReward.for_apprentice(feature_map_of(config), w)
    settings = dataclasses.replace(
        agent_settings(config.apprentice, config.features.gamma), timesteps=cfg.timesteps
    )
    seed = agent_seed(cfg.seed, method, env_id)
    log(f"transfer: {method} in {env_id}: training from scratch on w = {np.round(reward.w, 3).tolist()}")
    start = time.perf_counter()
    model, metrics = train(
        settings,
        env_id,
        run.horizon,
        seed,
        Stream.TRANSFER_TRAIN,
        reward_fn=reward,
        goal_ok=goal_filter(config),
    )
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = make_staging_dir(folder)
    save_model(model, staging / "model.zip")
    seeds = episode_seeds(Stream.EVALUATION, run.seed, config.evaluate.episodes)
    with rollout_runner(config, env_id=env_id) as runner:
        episodes = runner.run(Saved(staging / "model.zip"), seeds)
    result = {
        "key": key,
        "method": method,
        "env_id": env_id,
        "seed": seed,
        "w": reward.w.tolist(),
        **metrics,
        **score(config, episodes),
        "wall_s": round(time.perf_counter() - start, 3),
    }
    (staging / "metrics.json").write_text(to_json(result), encoding="utf-8")
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(staging, folder)
    log(
        f"transfer: {method} in {env_id}: success {result['success_rate']:.3f} "
        f"({metrics['timesteps']} env steps, {result['wall_s']:.0f} s)"
    )
    return result


def run_transfer(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Every method's reward, a fresh agent per env of [transfer] envs -> ``transfer/results.json``."""
    methods = list(config.irl.methods)
    for method in methods:
        require(paths.history(method), f"learn --method {method}")
    stamp = StageStamp("transfer", config, paths)
    if stamp.skip(force, log):
        return
    if force and paths.transfer_dir.exists():
        shutil.rmtree(paths.transfer_dir)
    agents = []
    for method in methods:
        index, w = transfer_weights(load_history(paths.history(method), method))
        for env_id in config.transfer.envs:
            result = _train_and_score(config, paths, method, env_id, w, log)
            agents.append({**result, "from_apprentice": index})
    write_json(
        paths.transfer_results,
        {
            "envs": list(config.transfer.envs),
            "timesteps": config.transfer.timesteps,
            "which_w": "the apprentice with the largest mixture weight (ties: the later apprentice)",
            "agents": agents,
        },
    )
    stamp.record()
    log(f"transfer: {len(agents)} agents -> {paths.transfer_results}")
